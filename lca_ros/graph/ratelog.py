"""Rate-limited warnings: one log line per (topic, reason) and a cap on lines per second.

A flood of bad samples must not become a flood of log lines: writing them would starve the
node's own spin loop (its heartbeat) and fill the disk. :class:`RateLimitedLog` logs the first
sample of each (topic, reason) at once, then at most one line per ``period`` s for that key
(with the count dropped since), and never more than ``max_per_s`` lines per second in all.
"""

from __future__ import annotations

import time

__all__ = ["RateLimitedLog"]


class RateLimitedLog:
    """``warn(topic, reason)`` -> ``"rejected a sample on TOPIC: REASON"`` on ``logger``, rate limited."""

    def __init__(self, logger, period: float = 10.0, max_per_s: float = 5.0, max_keys: int = 1000,
                 clock=time.monotonic) -> None:
        self.logger, self.period, self.max_per_s, self.max_keys = logger, period, max_per_s, max_keys
        self.clock = clock
        self.keys: dict[tuple[str, str], list] = {}  # key -> [last logged at, count since]
        self.window_start, self.in_window = -float("inf"), 0
        self.total = 0  # every rejection, logged or not

    def warn(self, topic: str, reason: str, line: str | None = None) -> bool:
        """Count one rejected sample; log it (``line``, default ``rejected a sample on TOPIC:
        REASON``) if the limits allow. Returns whether it logged."""
        self.total += 1
        now = self.clock()
        key = (topic, reason[:200])
        entry = self.keys.get(key)
        if entry is not None and now - entry[0] < self.period:
            entry[1] += 1
            return False
        if now - self.window_start >= 1.0:
            self.window_start, self.in_window = now, 0
        if self.in_window >= self.max_per_s:
            if entry is not None:
                entry[1] += 1
            return False
        self.in_window += 1
        more = f" (and {entry[1]} more since)" if entry is not None and entry[1] else ""
        self.logger.warn(f"{line or f'rejected a sample on {topic}: {key[1]}'}{more}")
        if entry is None and len(self.keys) >= self.max_keys:
            self.keys.clear()
        self.keys[key] = [now, 0]
        return True
