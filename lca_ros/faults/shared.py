"""The serving graph the ``input-*`` and ``forged-ids`` trials of one kind share (:class:`SharedGraphs`).

It runs in the default namespace, where the hostile participants speak, so one is up at a time: asking
for another key's stops the first. Before each trial a health check (its launcher alive, serving
within 30 s); one a trial left broken is started again. With each graph comes its baseline: the
wall time and closed loop of the trials' goal (an executed goal from the scenario's ``x0``) without
a fault, timed after one warm goal.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable

from .. import api
from ..graph.topics import NAMESPACE

__all__ = ["SharedGraphs"]


class SharedGraphs:
    """Serving graphs of ``scenario`` by key; ``log_dir(name, index)`` is the report's log folder (or None)."""

    def __init__(self, scenario: str, log_dir: Callable[[str, int], str | None]) -> None:
        self.scenario, self.log_dir = scenario, log_dir
        self.graphs: dict = {}  # key -> ServingGraph (entered)
        self.base: dict = {}  # key -> (the goal's wall s, its closed loop) without a fault

    def graph(self, key: str, *args: str, fresh: bool = False):
        """``(ServingGraph, (baseline wall s, baseline closed loop))`` of ``key``
        (``lca-ros launch SCENARIO --serve ARGS``); ``fresh``: started anew for this trial."""
        from ..client import ClientError  # noqa: PLC0415  (rclpy only where a trial runs)
        from ..experiments.serving import ServingGraph  # noqa: PLC0415  (as above)

        for other in [k for k in self.graphs if k != key or fresh]:
            self._stop(other)
        g = self.graphs.get(key)
        if g is not None:
            try:
                if g.proc.poll() is not None:
                    raise ClientError("its launcher exited")
                g.client.wait_until_serving(30.0)
            except ClientError:
                self._stop(key)
                g = None
        if g is None:
            log = self.log_dir(f"serving-{key}", 0)
            g = self.graphs[key] = ServingGraph(self.scenario, NAMESPACE, *args,
                                                *(["--log-dir", log] if log else [])).__enter__()
        if key not in self.base:  # the same goal without a fault: warm, then timed
            x0 = api.resolve(self.scenario, 0, 0).problem.x0
            g.client.solve(x0, execute=True)
            t0 = time.monotonic()
            a = g.client.solve(x0, execute=True)
            self.base[key] = (time.monotonic() - t0, a.closed_loop)
        return g, self.base[key]

    def log(self, key: str, node: str) -> str | None:
        """The log of node ``node`` of the graph of ``key`` (with a log folder)."""
        folder = self.log_dir(f"serving-{key}", 0)
        return None if folder is None else os.path.join(folder, f"{node}.log")

    def _stop(self, key: str) -> None:
        self.graphs.pop(key).__exit__(None, None, None)
        self.base.pop(key, None)

    def close(self) -> None:
        """Stop every graph (the baselines go with them)."""
        for key in list(self.graphs):
            self._stop(key)
