"""A bound on what a process writes to stderr, the middleware's own lines included.

A flood of malformed samples makes the layers below Python print a line per sample (the Fast DDS
type support's ``sequence size exceeds remaining buffer``, rcutils' errors): 10,000 raw Duals once
wrote 7,935 lines into a node's log. Those lines never pass through Python's logging, so
:class:`~lca_ros.graph.ratelog.RateLimitedLog` cannot see them. :func:`limit_stderr` moves file
descriptor 2 onto a pipe read by a thread that passes at most ``rate`` lines per second (a token
bucket of ``burst`` lines) to the real stderr and counts the others; once a second, and at exit,
it writes how many it dropped and the last one of them::

    [lca_ros] dropped 1995 stderr lines in 1.0 s (last: sequence size exceeds remaining buffer)

Everything the process prints to stderr (Python's ``sys.stderr``, rclpy's loggers, C libraries)
goes through it; stdout is untouched. At exit the pipe is drained and stderr restored, so the last
line a failing process prints (its reason) is written even when the bucket is empty.
"""

from __future__ import annotations

import atexit
import os
import select
import sys
import threading
import time

__all__ = ["StderrLimit", "limit_stderr"]

_installed: StderrLimit | None = None


class StderrLimit:
    """The reader thread of :func:`limit_stderr`; ``passed`` and ``dropped`` count lines."""

    def __init__(self, rate: float, burst: int, clock=time.monotonic) -> None:
        self.rate, self.burst, self.clock = float(rate), int(burst), clock
        self.tokens, self.t_last = float(burst), clock()
        self.passed = self.dropped = 0
        self.last_was_dropped = False  # the latest line: at exit it is written whatever the bucket says
        self.dropped_since, self.last_dropped, self.window_start = 0, b"", clock()
        self.real = os.dup(2)
        read, write = os.pipe()
        self.read = read
        os.dup2(write, 2)
        os.close(write)
        self.thread = threading.Thread(target=self._run, name="lca_ros-stderr", daemon=True)
        self.thread.start()

    # ---- the token bucket ------------------------------------------------------------------------------
    def take(self, line: bytes) -> bool:
        """Count ``line``; whether it may be written now."""
        now = self.clock()
        self.tokens = min(self.burst, self.tokens + (now - self.t_last) * self.rate)
        self.t_last = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            self.passed += 1
            self.last_was_dropped = False
            return True
        self.last_was_dropped = True
        self.dropped += 1
        self.dropped_since += 1
        self.last_dropped = line
        return False

    def report(self, force: bool = False) -> None:
        """The dropped-lines line, at most once a second (``force``: now, and the process's latest
        line itself if it was one of them)."""
        now = self.clock()
        if not self.dropped_since or (not force and now - self.window_start < 1.0):
            return
        last = self.last_dropped.decode("utf-8", "replace").strip()[:200]
        msg = f"[lca_ros] dropped {self.dropped_since} stderr lines in {now - self.window_start:.1f} s (last: {last})\n"
        self._write(msg.encode())
        if force and self.last_was_dropped:
            self._write(self.last_dropped if self.last_dropped.endswith(b"\n") else self.last_dropped + b"\n")
        self.dropped_since, self.window_start = 0, now

    # ---- the thread --------------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        try:
            os.write(self.real, data)
        except OSError:
            pass

    def _run(self) -> None:
        pending = b""
        while True:
            try:
                if not select.select([self.read], [], [], 1.0)[0]:
                    self.report()  # a quiet second after a flood: say what it dropped
                    continue
                chunk = os.read(self.read, 1 << 16)
            except OSError:
                chunk = b""
            if not chunk:
                break
            self.report()
            pending += chunk
            *lines, pending = pending.split(b"\n")
            out = [line + b"\n" for line in lines if self.take(line + b"\n")]
            if out:
                self._write(b"".join(out))
        if pending and self.take(pending + b"\n"):
            self._write(pending + b"\n")
        self.report(force=True)

    def close(self, timeout: float = 2.0) -> None:
        """Restore fd 2 (closing the pipe's last writer) and let the thread drain what is left."""
        try:
            sys.stderr.flush()
        except (OSError, ValueError):
            pass
        os.dup2(self.real, 2)
        self.thread.join(timeout)


def limit_stderr(rate: float = 5.0, burst: int = 5) -> StderrLimit:
    """Bound this process's stderr to ``rate`` lines/s (bursts of ``burst``), once per process
    (a second call returns the first one's limit). Undone at exit."""
    global _installed
    if _installed is None:
        _installed = StderrLimit(rate, burst)
        atexit.register(_installed.close)
    return _installed
