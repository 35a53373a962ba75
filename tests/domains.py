"""The tests' ROS_DOMAIN_ID (tests/conftest.py sets it once, for every test and node process of a run)."""

from __future__ import annotations

import os
import random

__all__ = ["DOMAINS", "private_domain"]

#: ROS 2's domain ids for Linux: 0..101 (from 102 a participant's ports can fall into the ephemeral range,
#: 32768 and up); 0, every shell's default, is left to the user
DOMAINS = range(1, 102)


def private_domain(environ=os.environ, pid: int | None = None) -> int:
    """This test process's ROS_DOMAIN_ID in :data:`DOMAINS`: one per process, drawn by its pid (concurrent
    runs on one machine rarely meet), and under pytest-xdist from the worker's own slice (``gwK`` of
    ``PYTEST_XDIST_WORKER_COUNT``: two workers never share a domain)."""
    lo, hi = DOMAINS.start, DOMAINS.stop - 1
    worker, count = environ.get("PYTEST_XDIST_WORKER", ""), int(environ.get("PYTEST_XDIST_WORKER_COUNT") or 1)
    if worker.startswith("gw") and worker[2:].isdigit() and count > 1:
        size = len(DOMAINS) // count
        k = int(worker[2:]) % count
        lo, hi = lo + k * size, lo + (k + 1) * size - 1
    return random.Random(os.getpid() if pid is None else pid).randint(lo, hi)
