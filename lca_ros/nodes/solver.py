"""What the planner, tracker and dual nodes share: the solve in progress, its message buffers and
the SolveRequest handling (:class:`SolverNode`), and the per-request problem (:class:`ProblemCache`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..api.problems import resolve
from ..api.spec import InputError
from ..core import shrinking
from ..core.result import initial_inputs
from ..core.tighten import tighten
from ..graph.diagnostics import Health
from .arbiter import ABANDON_AFTER_S, ITERATION_WINDOW, OWN_IDS_AHEAD, SEEN_IDS, Request, RequestArbiter, Running
from .params import declare
from .protocol import parse_request, parse_trajectory
from .rejections import guarded, reject

__all__ = ["ABANDON_AFTER_S", "ITERATION_WINDOW", "OWN_IDS_AHEAD", "SEEN_IDS", "ProblemCache", "SolveState",
           "SolverNode", "buffer_put", "drop_older"]


@dataclass
class SolveState:
    """Bookkeeping of the solve a node is working on."""

    solve_id: int
    problem: object
    x0: np.ndarray
    x: np.ndarray | None  # x^k (the planner and the dual: None until the tracker's Trajectory(s, 0) brings x^0)
    u: np.ndarray  # u^k
    k: int = 0
    active: bool = True
    key: object = None  # goal key of the layer objects
    start: int = 0  # shrinking horizon: the original step the plan starts at (0: the problem as it is)
    margin: float = 0.0  # the distance its sets are tightened by (lca_ros.core.tighten; 0: none)
    progress_at: float = 0.0  # time.monotonic() of its last new iteration
    own: bool = True  # requested by this node's graph (see SolverNode)


class ProblemCache:
    """The node's problem for a SolveRequest: the spec's problem with ``x0`` replaced, and, when
    the request carries a goal, the scenario re-resolved with that goal (layer objects cached)."""

    def __init__(self, spec, target: str, ic: int, seed: int, overrides: dict, logger) -> None:
        self.spec, self.target, self.ic, self.seed = spec, target, ic, seed
        self.overrides, self.logger = dict(overrides or {}), logger
        self._by_goal: dict = {None: spec.problem}
        self._advanced: dict = {}  # (goal key, start step, margin) -> the shrinking-horizon, tightened problem

    def base(self, goal=None):
        key = None if goal is None or np.allclose(goal, self.spec.problem.goal) else tuple(np.round(goal, 12))
        if key not in self._by_goal:
            try:
                self._by_goal[key] = resolve(self.target, self.ic, self.seed,
                                                 {**self.overrides, "goal": list(key)}).problem
            except InputError as e:
                self.logger.warn(f"goal {list(key)} not supported by {self.target} ({e}); keeping its goal")
                self._by_goal[key] = self.spec.problem
        return key, self._by_goal[key]

    def advanced(self, key, base, start: int, margin: float = 0.0):
        """``base`` (the problem of goal ``key``) advanced to original step ``start``, its sets tightened by
        ``margin`` (:func:`lca_ros.core.tighten.tighten`), cached."""
        if (key, start, margin) not in self._advanced:
            self._advanced[(key, start, margin)] = tighten(shrinking.advance(base, start) if start else base, margin)
        return self._advanced[(key, start, margin)]

    def for_request(self, x0, goal=None, start: int = 0, margin: float = 0.0):
        """The problem of a request: the goal's, advanced to original step ``start`` (shrinking
        horizon, :func:`lca_ros.core.shrinking.advance`), tightened by ``margin`` and from ``x0``."""
        key, base = self.base(goal)
        if start or margin:
            return key, self.advanced(key, base, int(start), float(margin)).replace(x0=np.asarray(x0, dtype=float))
        if np.array_equal(np.asarray(x0, dtype=float), np.asarray(base.x0, dtype=float)):
            return key, base
        return key, base.replace(x0=np.asarray(x0, dtype=float))


def buffer_put(buf: dict, key, value, keep=lambda key: False, limit: int = 64) -> None:
    """``buf[key] = value``; beyond ``limit`` entries for which ``keep(key)`` is false, the oldest
    such entries (insertion order) go first."""
    buf[key] = value
    others = [k for k in buf if not keep(k)]
    for k in others[: max(0, len(others) - limit)]:
        del buf[k]


def drop_older(buf: dict, solve_id: int) -> None:
    for key in [k for k in buf if k[0] < solve_id]:
        del buf[key]


class SolverNode:
    """What the planner, tracker and dual nodes share: the solve in progress, its message buffers
    (:attr:`refs`, :attr:`duals`, :attr:`trajs`, each keyed by ``(solve_id, iteration)``; a node
    fills those it reads) and the SolveRequest handling, which starts every layer from the same
    initial guess as ``solve_admm`` (``u^0`` from the request, ``x^0`` its rollout by the tracker,
    Trajectory(s, 0): the planner and the dual need no dynamics, so they load no JAX).

    Which request starts, waits, preempts or is refused, and which protocol messages are taken, is
    the pure :class:`~.arbiter.RequestArbiter`'s (:attr:`arbiter`; the policy is its module's
    docstring); the node asks it and does what it answers: starts a solve, ends one (preempted,
    canceled, abandoned or no longer serving) or logs a rejection."""

    role = ""  # the node's role (planner, tracker, dual): which settings it declares
    first_iteration = 0  # the iteration whose input the node waits for first

    def __init__(self, spec, cache: "ProblemCache", node) -> None:
        self.spec, self.cache, self.node = spec, cache, node
        self.params = declare(node, self.role, spec.options)  # its ROS parameters (graph_id, its options)
        self.solve: SolveState | None = None
        self.graph_id = int(self.params["graph_id"])
        self.arbiter = RequestArbiter(self.graph_id)
        self.refs: dict = {}  # Reference(s, k) -> the node's parse of it (tracker, dual)
        self.duals: dict = {}  # Dual(s, k) -> the node's parse of it (planner, tracker)
        self.trajs: dict = {}  # Trajectory(s, k) -> (x, u, msg) (planner, dual)
        node.create_timer(0.5, self.abandon_stalled)

    @property
    def waiting(self):
        """The SolveRequest that waits for the solve in progress (None: none)."""
        w = self.arbiter.waiting
        return None if w is None else w.payload

    @property
    def serving(self) -> bool:
        """A managed node between activate and deactivate (always, unmanaged)."""
        return self.arbiter.serving

    def health(self):
        """What ``/diagnostics`` says of the layer (:mod:`.health`): the solve under way, if any."""
        s = self.solve
        return Health(values={"solving": self.running(), "solve_id": None if s is None else s.solve_id,
                              "iteration": None if s is None else s.k,
                              "serving": "yes" if self.serving else "no (inactive)"})

    @property
    def current(self) -> int:
        """The id of the solve in progress (or the last one), 0 before the first."""
        return 0 if self.solve is None else self.solve.solve_id

    def running(self) -> bool:
        return self.solve is not None and self.solve.active

    def under_way(self) -> Running | None:
        """The solve in progress as the arbiter sees it (None: none)."""
        s = self.solve
        return Running(s.solve_id, s.own, s.k, s.progress_at) if self.running() else None

    def own(self, msg) -> bool:
        """Whether SolveRequest ``msg`` is this node's graph's (every request is, without a graph_id)."""
        return self.arbiter.own(int(msg.graph_id))

    @guarded
    def on_request(self, msg) -> None:
        """SolveRequest: what the arbiter decides (see the class)."""
        if not msg.cancel and self.serving:
            parse_request(msg, self.spec.problem)
        req = Request(int(msg.solve_id), int(msg.graph_id), bool(msg.cancel), msg)
        d = self.arbiter.decide(req, self.under_way())
        s = self.solve
        if d.action == "reject":
            reject(self, msg, d.reason)
        elif d.action == "start":
            self.begin(msg)
        elif d.action == "preempt":
            self.node.get_logger().info(f"preempted solve {s.solve_id} (not this graph's request) for solve "
                                        f"{req.solve_id}")
            self.end(s)
        elif d.action == "cancel":
            self.node.get_logger().info(f"canceled solve {s.solve_id} at iteration {s.k}")
            self.end(s)

    def set_serving(self, serving: bool) -> None:
        """Activate (True) or deactivate (False) the node: inactive, it ends its solve and takes no request."""
        self.arbiter.set_serving(serving)
        if not serving and self.running():
            self.node.get_logger().info(f"inactive: ended solve {self.solve.solve_id} at iteration {self.solve.k}")
            self.end(self.solve)

    def was_requested(self, sid: int) -> bool:
        """Whether a request of id ``sid`` (the graph's or foreign) was seen."""
        return self.arbiter.was_requested(sid)

    def begin(self, msg) -> "SolveState":
        """Start the solve of SolveRequest ``msg`` and run what its buffered inputs allow."""
        x0, u_init, goal = parse_request(msg, self.spec.problem)
        start = int(msg.start_step)
        if start >= self.spec.problem.N:
            raise ValueError(f"SolveRequest.start_step: must be below the horizon {self.spec.problem.N}, got {start}")
        margin = float(msg.margin)
        key, problem = self.cache.for_request(x0, goal, start, margin)
        x, u = self.initial_iterate(problem, u_init)
        sid = int(msg.solve_id)
        self.solve = SolveState(sid, problem, x0, x, u, k=self.first_iteration, key=key, start=start,
                                own=self.own(msg), margin=margin)
        self.solve.progress_at = time.monotonic()
        for buf in (self.refs, self.duals, self.trajs):  # what is left of other solves that were requested is stale
            for k in [k for k in buf if k[0] != sid and self.was_requested(k[0])]:
                del buf[k]
        self.started(self.solve, msg)
        return self.solve

    def initial_iterate(self, problem, u_init):
        """``(x^0, u^0)`` of a solve: ``u^0`` as ``solve_admm``'s (:func:`~lca_ros.core.result.initial_inputs`),
        ``x^0`` None: its rollout is the tracker's (the one layer with the dynamics), which publishes it as
        Trajectory(s, 0) (:meth:`TrackerNode.initial_iterate <lca_ros.nodes.tracker.TrackerNode.initial_iterate>`)."""
        return None, initial_inputs(problem, u_init)

    def started(self, s: "SolveState", msg) -> None:
        """What the node does when solve ``s`` starts (default: run what is buffered)."""
        self.advance()

    def end(self, s: "SolveState") -> None:
        """Solve ``s`` is over (converged, finished, canceled or abandoned): start the waiting request."""
        s.active = False
        req = self.arbiter.take_waiting()
        if req is not None:
            self.begin(req.payload)

    def abandon_stalled(self) -> None:
        """The arbiter's stall rule, on a timer: a solve without progress ends for the waiting request."""
        s = self.solve
        if self.arbiter.abandon(self.under_way(), time.monotonic()):
            self.node.get_logger().warn(f"abandoned solve {s.solve_id} at iteration {s.k} (no input for "
                                        f"{ABANDON_AFTER_S:g} s) for solve {self.waiting.solve_id}")
            self.end(s)

    def accepts(self, solve_id: int, k: int) -> bool:
        """Whether iteration ``k`` of solve ``solve_id`` may be buffered (the arbiter's window)."""
        return self.arbiter.window(solve_id, k, self.under_way()) is None

    @guarded
    def on_trajectory(self, msg) -> None:
        """Trajectory(s, k) -> ``trajs[(s, k)] = (x, u, msg)`` (the planner and the dual need ``x, u``;
        the dual republishes the final ``msg`` as the solution)."""
        x, u, _ = parse_trajectory(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep(self.trajs, msg, (x, u, msg))

    def in_window(self, msg) -> bool:
        """:meth:`accepts` for a protocol message; a refused one is logged (rate limited)."""
        why = self.arbiter.window(int(msg.solve_id), int(msg.iteration), self.under_way())
        if why is not None:
            reject(self, msg, why)
        return why is None

    def keep(self, buf: dict, msg, value) -> None:
        """Buffer one message's arrays in ``buf`` (one of the node's buffers), then run whatever
        iterations are now complete."""
        s = self.solve
        key = (int(msg.solve_id), int(msg.iteration))
        if key in buf:  # the first sample of an iteration wins
            reject(self, msg, "duplicate iteration")
            return
        current = None if s is None else s.solve_id
        buffer_put(buf, key, value, keep=lambda key: self.arbiter.keeps(key[0], current))
        k = None if s is None else s.k
        self.advance()
        if s is not None and s.k != k:
            s.progress_at = time.monotonic()

    def advance(self) -> None:  # pragma: no cover - each node defines its layer's step
        raise NotImplementedError
