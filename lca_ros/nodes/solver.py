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
from ..core.admm import initial_guess
from ..core.tighten import tighten
from ..graph.diagnostics import Health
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
    x: np.ndarray  # x^k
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


#: A layer node takes iteration ``k`` of the solve it works on only for ``k`` in
#: ``[s.k - 1, s.k + ITERATION_WINDOW]`` (the ring never runs further ahead); an early message of a
#: solve whose request has not arrived yet only for ``k <= ITERATION_WINDOW``.
ITERATION_WINDOW = 2
#: A solve with no new iteration for this long is abandoned when another request waits for it.
ABANDON_AFTER_S = 5.0
SEEN_IDS = 4096  # request ids remembered (the graph's and foreign ones apart), to refuse duplicates and replays
#: With a graph id, the solve ids up to this many beyond the graph's latest are the graph's (its
#: plant counts them up by one): a foreign request there could collide with a solve of the graph's
#: own (its protocol messages carry the id alone), so it is refused.
OWN_IDS_AHEAD = 2**20


class SolverNode:
    """What the planner, tracker and dual nodes share: the solve in progress, its message
    buffers (named in ``buffers``, keyed by ``(solve_id, iteration)``) and the SolveRequest
    handling, which starts every layer from the same initial guess as ``solve_admm``.

    Ordering without knowing who published a request (rclpy gives a subscription no publisher
    gid): solve ids are not compared, so no id, however large, makes a later one stale. Whose a
    request is comes first (the graph's own: ``SolveRequest.graph_id`` equal to the node's
    ``graph_id`` parameter; every request, for a node without one), before any other rule: the
    graph's and foreign requests have their ids apart, so a foreign request never burns an id
    of the graph's, and a foreign id within :data:`OWN_IDS_AHEAD` of the graph's latest is
    refused. A request whose id was seen already (among its kind) is a duplicate (ignored). One
    solve runs at a time; a request that comes while one runs waits and starts when it ends (the
    latest waiting request wins: a flood is coalesced); a solve without progress for
    :data:`ABANDON_AFTER_S` while a request waits is abandoned. The graph's own requests come
    first: one preempts a solve of a foreign request at once, and a foreign request neither
    displaces a waiting own one nor abandons an own solve. Protocol messages are buffered only
    for the solve in progress within its iteration window, or as early messages of a solve not
    yet requested (bounded).

    A ``cancel`` request (the graph's own only) ends the solve of its id at once, or drops it from
    waiting: no final Dual follows (the plant canceled or aborted its goal). While the node is not
    ``serving`` (a managed node that is inactive: ``lca-ros launch --serve``) it refuses every request
    and ends the solve under way."""

    role = ""  # the node's role (planner, tracker, dual): which settings it declares
    buffers: tuple[str, ...] = ()
    first_iteration = 0  # the iteration whose input the node waits for first

    def __init__(self, spec, cache: "ProblemCache", node) -> None:
        self.spec, self.cache, self.node = spec, cache, node
        self.params = declare(node, self.role, spec.options)  # its ROS parameters (graph_id, its options)
        self.solve: SolveState | None = None
        self.waiting = None  # the latest SolveRequest that came while a solve was running
        self.seen: dict[int, None] = {}  # the graph's request ids seen, oldest first (bounded)
        self.seen_foreign: dict[int, None] = {}  # foreign request ids seen (bounded)
        self.own_latest = 0  # the graph's latest request id
        self.graph_id = int(self.params["graph_id"])
        self.serving = True  # a managed node between activate and deactivate (always, unmanaged)
        for name in self.buffers:
            setattr(self, name, {})
        node.create_timer(0.5, self.abandon_stalled)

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

    def own(self, msg) -> bool:
        """Whether SolveRequest ``msg`` is this node's graph's (every request is, without a graph_id)."""
        return self.graph_id == 0 or int(msg.graph_id) == self.graph_id

    @guarded
    def on_request(self, msg) -> None:
        """SolveRequest: start it now, or let it wait for the solve in progress (see the class)."""
        if msg.cancel:
            self.cancel(msg)
            return
        if not self.serving:
            reject(self, msg, "inactive (a managed node that is not active)")
            return
        parse_request(msg, self.spec.problem)
        sid, own = int(msg.solve_id), self.own(msg)
        why = self.refused(sid, own)
        if why is not None:
            reject(self, msg, why)
            return
        seen = self.seen if own else self.seen_foreign
        seen[sid] = None
        while len(seen) > SEEN_IDS:
            del seen[next(iter(seen))]
        if own:
            self.own_latest = max(self.own_latest, sid)
        s = self.solve
        if not self.running():
            self.begin(msg)
        elif own and not s.own:  # the graph's own request preempts a foreign solve at once
            self.node.get_logger().info(f"preempted solve {s.solve_id} (not this graph's request) for solve {sid}")
            self.waiting = msg
            self.end(s)
        elif own or self.waiting is None or not self.own(self.waiting):
            self.waiting = msg  # the latest wins, but never a foreign request over an own one
        else:
            reject(self, msg, "not this graph's request, and one of its own waits")

    def cancel(self, msg) -> None:
        """SolveRequest(cancel): the graph's own solve ``msg.solve_id`` ends now (or stops waiting)."""
        sid = int(msg.solve_id)
        if not self.own(msg):
            reject(self, msg, "a cancel that is not this graph's")
            return
        if self.waiting is not None and int(self.waiting.solve_id) == sid:
            self.waiting = None
        s = self.solve
        if s is not None and s.active and s.solve_id == sid:
            self.node.get_logger().info(f"canceled solve {sid} at iteration {s.k}")
            self.end(s)

    def set_serving(self, serving: bool) -> None:
        """Activate (True) or deactivate (False) the node: inactive, it ends its solve and takes no request."""
        self.serving = bool(serving)
        if not serving:
            self.waiting = None
            if self.running():
                self.node.get_logger().info(f"inactive: ended solve {self.solve.solve_id} at iteration {self.solve.k}")
                self.end(self.solve)

    def refused(self, sid: int, own: bool) -> str | None:
        """Why a request of id ``sid`` (the graph's own or not) is refused before any ordering, or None."""
        if own:
            return "duplicate solve id" if sid in self.seen else None
        if self.graph_id and sid <= self.own_latest + OWN_IDS_AHEAD:
            return (f"not this graph's request, with an id the graph's own may take (up to "
                    f"{self.own_latest + OWN_IDS_AHEAD})")
        return "duplicate solve id (not this graph's request)" if sid in self.seen_foreign else None

    def was_requested(self, sid: int) -> bool:
        """Whether a request of id ``sid`` (the graph's or foreign) was seen."""
        return sid in self.seen or sid in self.seen_foreign

    def begin(self, msg) -> "SolveState":
        """Start the solve of SolveRequest ``msg`` and run what its buffered inputs allow."""
        x0, u_init, goal = parse_request(msg, self.spec.problem)
        start = int(msg.start_step)
        if start >= self.spec.problem.N:
            raise ValueError(f"SolveRequest.start_step: must be below the horizon {self.spec.problem.N}, got {start}")
        margin = float(msg.margin)
        key, problem = self.cache.for_request(x0, goal, start, margin)
        x, u = initial_guess(problem, u_init)
        sid = int(msg.solve_id)
        self.solve = SolveState(sid, problem, x0, x, u, k=self.first_iteration, key=key, start=start,
                                own=self.own(msg), margin=margin)
        self.solve.progress_at = time.monotonic()
        for name in self.buffers:  # what is left of other solves that were requested is stale
            buf = getattr(self, name)
            for k in [k for k in buf if k[0] != sid and self.was_requested(k[0])]:
                del buf[k]
        self.started(self.solve, msg)
        return self.solve

    def started(self, s: "SolveState", msg) -> None:
        """What the node does when solve ``s`` starts (default: run what is buffered)."""
        self.advance()

    def end(self, s: "SolveState") -> None:
        """Solve ``s`` is over (converged, finished or abandoned): start the waiting request."""
        s.active = False
        if self.waiting is not None:
            msg, self.waiting = self.waiting, None
            self.begin(msg)

    def abandon_stalled(self) -> None:
        s = self.solve
        if self.waiting is not None and s is not None and s.active and (self.own(self.waiting) or not s.own) \
                and time.monotonic() - s.progress_at > ABANDON_AFTER_S:
            self.node.get_logger().warn(f"abandoned solve {s.solve_id} at iteration {s.k} (no input for "
                                        f"{ABANDON_AFTER_S:g} s) for solve {self.waiting.solve_id}")
            self.end(s)

    def accepts(self, solve_id: int, k: int) -> bool:
        """Whether iteration ``k`` of solve ``solve_id`` may be buffered (see the class)."""
        s = self.solve
        if s is not None and s.active and solve_id == s.solve_id:
            return s.k - 1 <= k <= s.k + ITERATION_WINDOW
        pending = not self.was_requested(solve_id) or (self.waiting is not None and solve_id == self.waiting.solve_id)
        return pending and 0 <= k <= ITERATION_WINDOW

    @guarded
    def on_trajectory(self, msg) -> None:
        """Trajectory(s, k) -> ``trajs[(s, k)] = (x, u, msg)`` (the planner and the dual need ``x, u``;
        the dual republishes the final ``msg`` as the solution)."""
        x, u, _ = parse_trajectory(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep("trajs", msg, (x, u, msg))

    def in_window(self, msg) -> bool:
        """:meth:`accepts` for a protocol message; a refused one is logged (rate limited)."""
        if self.accepts(int(msg.solve_id), int(msg.iteration)):
            return True
        sid, s = int(msg.solve_id), self.solve
        if s is not None and s.active and sid == s.solve_id:
            why = f"iteration outside the window of solve {sid} (at iteration {s.k})"
        elif self.was_requested(sid):
            why = "stale (that solve is over or was superseded)"
        else:
            why = f"iteration beyond {ITERATION_WINDOW} of a solve not requested"
        reject(self, msg, why)
        return False

    def keep(self, buffer: str, msg, value) -> None:
        """Buffer one message's arrays, then run whatever iterations are now complete."""
        s = self.solve
        key = (int(msg.solve_id), int(msg.iteration))
        if key in getattr(self, buffer):  # the first sample of an iteration wins
            reject(self, msg, "duplicate iteration")
            return
        waiting = None if self.waiting is None else int(self.waiting.solve_id)
        # entries of the solve under way and of the waiting request are kept; early messages of
        # solves not requested (bounded) go first
        buffer_put(getattr(self, buffer), key, value,
                   keep=lambda key: (s is not None and key[0] == s.solve_id) or key[0] == waiting)
        k = None if s is None else s.k
        self.advance()
        if s is not None and s.k != k:
            s.progress_at = time.monotonic()

    def advance(self) -> None:  # pragma: no cover - each node defines its layer's step
        raise NotImplementedError
