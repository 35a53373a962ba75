"""The serving graphs the trials of one kind share (:class:`SharedGraphs`): in the default namespace
for the ``input-*`` and ``forged-ids`` kinds, split across two hosts for the two-host and loss kinds.

It runs in the default namespace, where the hostile participants speak, so one is up at a time: asking
for another key's stops the first. Before each trial a health check (its launcher alive, serving
within 30 s); one a trial left broken is started again. With each graph comes its baseline: the
wall time and closed loop of the trials' goal (an executed goal from the scenario's ``x0``) without
a fault, timed after one warm goal.

The split graph (:meth:`SharedGraphs.split`: :class:`~.split.ServingSplit` on network namespaces of
its own) is health-checked the same way; its baseline is a goal's solve time (the plant's request to
final Dual) on a serving graph in this namespace, the same goal without the veth.
"""

from __future__ import annotations

import contextlib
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
        self._split = None  # (ExitStack, ServingSplit) while up
        self.split_base_s: float | None = None  # a goal's solve time on loopback (serving)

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

    def split(self, overrides: dict, timeout: float = 300.0):
        """``(ServingSplit, loopback solve s)``: the serving graph split across two hosts (started on
        first use, or anew when a process of it exited) and the same goal's solve time on loopback."""
        from . import netns  # noqa: PLC0415  (namespaces only where a split trial runs)
        from .split import ServingSplit  # noqa: PLC0415  (as above)

        if self.split_base_s is None:
            self.split_base_s = self._loopback_solve_s(overrides)
        if self._split is not None and not self._split[1].alive():
            self._split[0].close()
            self._split = None
        if self._split is None:
            with contextlib.ExitStack() as stack:
                hosts = stack.enter_context(netns.two_hosts())
                g = stack.enter_context(ServingSplit(hosts, self.scenario, overrides, self.log_dir("split-serving", 0),
                                                     timeout))
                self._split = (stack.pop_all(), g)
        return self._split[1], self.split_base_s

    def _loopback_solve_s(self, overrides: dict) -> float:
        from ..experiments.serving import ServingGraph  # noqa: PLC0415  (rclpy only where a trial runs)

        for other in list(self.graphs):
            self._stop(other)
        p = api.resolve(self.scenario, 0, 0).problem
        args = [a for k, v in overrides.items() for a in ("--set", f"{k}={v}")]
        with ServingGraph(self.scenario, NAMESPACE, *args) as g:
            g.client.solve(p.x0)  # warm
            return float(g.client.solve(p.x0, problem=p).result.wall_time_s)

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
        if self._split is not None:
            self._split[0].close()
            self._split = None
