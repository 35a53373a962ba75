"""A bound on what a process writes to stderr, the middleware's own lines included.

A flood of malformed samples makes the layers below Python print a line per sample (the Fast DDS
type support's ``sequence size exceeds remaining buffer``, rcutils' errors): 10,000 raw Duals once
wrote 7,935 lines into a node's log. Those lines never pass through Python's logging, so
:class:`~lca_ros.graph.ratelog.RateLimitedLog` cannot see them. :func:`limit_stderr` moves file
descriptor 2 onto a pipe read by a small filter process (this file run as a script, standard
library only) that passes at most ``rate`` lines per second (a token bucket of ``burst`` lines) to
the real stderr and counts the others; once a second, and at exit, it writes how many it dropped
and the last one of them::

    [lca_ros] dropped 1995 stderr lines in 1.0 s (last: sequence size exceeds remaining buffer)

Everything the process prints to stderr (Python's ``sys.stderr``, rclpy's loggers, C libraries)
goes through it; stdout is untouched. At exit the pipe is drained and stderr restored, so the last
line a failing process prints (its reason) is written even when the bucket is empty. A process,
not a thread: a thread needs the GIL, and a node blocked in a C call that holds it (e.g. waiting
for a summary's acknowledgements) would hold back its own log lines; the filter ignores SIGINT
and SIGTERM (the launcher signals a node's whole process group) and ends when the pipe closes.
"""

from __future__ import annotations

import atexit
import os
import select
import signal
import subprocess
import sys
import time

__all__ = ["StderrLimit", "limit_stderr"]

_installed: tuple | None = None  # (filter process, the real stderr's fd)


class StderrLimit:
    """The filter of :func:`limit_stderr`: lines from fd ``read`` to fd ``real``; ``passed`` and
    ``dropped`` count them."""

    def __init__(self, rate: float, burst: int, read: int = 0, real: int = 1, clock=time.monotonic) -> None:
        self.rate, self.burst, self.clock = float(rate), int(burst), clock
        self.tokens, self.t_last = float(burst), clock()
        self.passed = self.dropped = 0
        self.last_was_dropped = False  # the latest line: at exit it is written whatever the bucket says
        self.dropped_since, self.last_dropped, self.window_start = 0, b"", clock()
        self.read, self.real = read, real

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

    # ---- the filter --------------------------------------------------------------------------------
    def _write(self, data: bytes) -> None:
        try:
            os.write(self.real, data)
        except OSError:
            pass

    def run(self) -> None:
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



def limit_stderr(rate: float = 5.0, burst: int = 5) -> None:
    """Bound this process's stderr to ``rate`` lines/s (bursts of ``burst``), once per process.
    Undone at exit (the filter drains the pipe, at most 2 s)."""
    global _installed
    if _installed is not None:
        return
    sys.stderr.flush()
    read, write = os.pipe()
    real = os.dup(2)
    proc = subprocess.Popen([sys.executable, "-I", "-S", os.path.abspath(__file__), str(rate), str(burst)],
                            stdin=read, stdout=real, stderr=subprocess.DEVNULL)
    os.close(read)
    os.dup2(write, 2)
    os.close(write)
    _installed = (proc, real)
    atexit.register(_restore)


def _restore(timeout: float = 2.0) -> None:
    """Put the real stderr back on fd 2 (the pipe's last writer here closes) and let the filter drain."""
    proc, real = _installed
    try:
        sys.stderr.flush()
    except (OSError, ValueError):
        pass
    os.dup2(real, 2)
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        pass


if __name__ == "__main__":  # the filter process: python -I -S stderr_limit.py RATE BURST
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    StderrLimit(float(sys.argv[1]), int(sys.argv[2])).run()
