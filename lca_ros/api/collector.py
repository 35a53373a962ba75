"""The launcher's listening node (:class:`Collector`): what the graph says and when, its fault
report, and the graph's answer to solve 1 (:func:`first_solve`)."""

from __future__ import annotations

import time

from ..core.result import SolveResult
from ..graph.liveliness import Watch, watched_by
from ..graph.ratelog import RateLimitedLog
from ..graph.topics import LAUNCHER, NODES, TOPICS, node_name
from ..nodes.process import announce_ready, parse_ready
from ..nodes.protocol import parse_dual, parse_reference, parse_trajectory
from ..nodes.rejections import reject
from ..nodes.summary import checked_summary

__all__ = ["Collector", "first_solve"]


class Collector:
    """The launcher's node: records what the graph says and when (its own requests, every Dual,
    the solutions, the plant's states and summary, each node's readiness) and watches each node's
    liveness (lease ``node_timeout``, :class:`~lca_ros.graph.liveliness.Watch`: a node said ready,
    and the plant once its first request came, must show its own sign of life within it). With a
    message key (the launcher's RosNode's) it takes only the authentic samples of the graph's."""

    read_topics = {"Reference": "solution/reference", "Trajectory": "solution/trajectory", "Dual": "dual"}

    def __init__(self, node, problem, verbose: bool = True, recorder=None, graph_id: int = 0,
                 node_timeout: float = 30.0) -> None:
        self.node, self.problem = node, problem
        self.graph_id = graph_id  # the launch's (0: every request is the graph's)
        self.t0 = time.monotonic()
        self.last = self.t0
        self.last_kind = None
        self.ready: set[str] = set()
        self.requests: dict[int, float] = {}
        self.refs, self.trajs = {}, {}
        self.duals: dict[int, list] = {}
        self.final: dict[int, tuple[int, float]] = {}
        self.oracle: dict[int, int] = {}
        self.summary = None
        self.steps = 0
        self.plan_solve = 0  # the solve whose plan the plant executes (its latest PlantState)
        self.states: dict[int, list] = {}  # the plant's state after each step (its PlantState), by step
        self.iteration: dict[int, int] = {}  # the latest Dual iteration of each solve
        self.ready_at: dict[str, float] = {}
        self.names = {role: node_name(role, node.namespace) for role in NODES}
        node.subscription(TOPICS["ready"], self.on_ready)
        self.watch = Watch(node, watched_by(LAUNCHER), node_timeout)
        self.subs = [node.subscription(TOPICS[name], callback) for name, callback in (
            ("solve_request", self.on_request), ("solution/reference", self.on_reference),
            ("solution/trajectory", self.on_trajectory), ("dual", self.on_dual), ("plant/summary", self.on_summary),
            ("plant/state", self.on_state))]
        self.pub_ready = node.publisher(TOPICS["ready"])
        checks = [lambda: all(s.get_publisher_count() >= 1 for s in self.subs)]
        if recorder is not None:  # the plant starts only once the bag too hears every publisher
            awaited = [t.full(node.namespace) for t in TOPICS.values() if t.awaited]
            checks.append(lambda: all(recorder.matched(t) >= 1 for t in awaited))
        announce_ready(node, self.pub_ready, checks, LAUNCHER, log=verbose)

    def on_ready(self, m) -> None:
        """A node's ``"ROLE NAME"``: it is ready, and the node of that role is called so (``__node``
        remaps). With a message key only an authentic one counts (a forged one would have a node
        that is still starting expected, and named lost)."""
        auth = self.node.authenticator
        if auth is not None:
            why = auth.check(m, TOPICS["ready"].full(self.node.namespace))
            if why is not None:
                self.bad_ready = getattr(self, "bad_ready", None) or RateLimitedLog(self.node.get_logger())
                self.bad_ready.warn(TOPICS["ready"].full(self.node.namespace), why)
                return
        announced = parse_ready(m.data)
        if announced is None:
            return
        role, name = announced
        if role in self.names:
            self.names[role] = name
        self.ready.add(name)
        self.ready_at.setdefault(name, time.monotonic())
        if role in self.watch.names:
            self.watch.expect(self.watch.names[role])

    def _progress(self, kind: str) -> None:
        self.last, self.last_kind = time.monotonic(), kind

    def on_request(self, m) -> None:
        """The graph's own requests (its plant's: ``graph_id``); a foreign one is no progress of the graph."""
        if self.graph_id and int(m.graph_id) != self.graph_id:
            return
        if not self.requests:  # the plant is up (it has no ready announcement): its signs of life are due
            self.watch.expect(self.names["plant"])
        self.requests.setdefault(int(m.solve_id), time.monotonic())
        self._progress("request")

    def on_reference(self, m) -> None:  # a solution's
        if m.solve_id == 1 and self.parses(parse_reference, m):
            self.refs.setdefault(int(m.iteration), m)

    def on_trajectory(self, m) -> None:  # a solution's
        if m.solve_id == 1 and self.parses(parse_trajectory, m):
            self.trajs.setdefault(int(m.iteration), m)

    def parses(self, parse, m) -> bool:
        """Whether ``parse(m, problem)`` takes ``m`` (a sample the answer is built from); else logged, rate limited."""
        try:
            parse(m, self.problem)
            return True
        except Exception as e:  # noqa: BLE001  (a foreign sample must not end the launcher)
            reject(self, m, str(e))
            return False

    def plants_solve(self, solve_id: int) -> bool:
        """Whether ``solve_id`` can be one of the graph's plant's solves: its ids count from 1, and
        a Dual may come before the launcher has taken its request (the next id); foreign ones are not."""
        return 1 <= solve_id <= max(self.requests, default=0) + 1

    def on_dual(self, m) -> None:
        if not self.parses(parse_dual, m):
            return
        self.duals.setdefault(int(m.solve_id), []).append(m)
        self.iteration[int(m.solve_id)] = max(self.iteration.get(int(m.solve_id), 0), int(m.iteration))
        self.oracle[int(m.solve_id)] = int(m.oracle_calls)
        if not self.plants_solve(int(m.solve_id)):
            return  # no progress of the graph
        if m.converged or m.finished:
            self.final.setdefault(int(m.solve_id), (int(m.iteration), time.monotonic()))
            self._progress("final")
            self.take_summary()
        else:
            self._progress("dual")

    def on_state(self, m) -> None:
        self.steps, self.plan_solve = int(m.step), int(m.solve_id)
        self.states[self.steps] = [float(v) for v in m.x]
        self._progress("state")

    def on_summary(self, m) -> None:
        """The plant's JSON summary, once it is one (:func:`checked_summary`) and solve 1 has ended;
        anything else on the topic is logged (rate limited) and ignored."""
        try:
            s = checked_summary(m.data)
        except ValueError as e:
            self.bad_summaries = getattr(self, "bad_summaries", None) or RateLimitedLog(self.node.get_logger())
            self.bad_summaries.warn(TOPICS["plant/summary"].full(self.node.namespace), str(e))
            return
        self.early_summary = s
        self.take_summary()

    def take_summary(self) -> None:
        """Accept the summary that came once the first solve's final Dual is here (it cannot be
        earlier: the plant runs the solution first)."""
        if getattr(self, "early_summary", None) is not None and 1 in self.final:
            self.summary, self.early_summary = self.early_summary, None
            self._progress("summary")

    def activity(self, node: str, mpc: bool) -> dict:
        """What the graph was doing when ``node`` failed: the solve under way (its id, latest ADMM
        iteration, whether it is an MPC re-solve) or none, and the plant's step and the solve whose
        plan it executes (with ``mpc``, the plant keeps executing that plan when a layer node fails)."""
        # a solve is under way from its request or, if the request was not taken yet, its first Dual
        under_way = {**self.requests, **dict.fromkeys(s for s in self.iteration if self.plants_solve(s))}
        waiting = [s for s in under_way if s not in self.final]
        out = {"node": node, "plant_step": self.steps, "plant_executing_solve": self.plan_solve}
        if waiting:
            s = max(waiting, key=lambda s: self.requests.get(s, float("inf")))
            out.update(solve=s, iteration=self.iteration.get(s, 0), mpc_resolve=bool(mpc and s > 1))
        text = (f"during solve {out['solve']}{' (an MPC re-solve)' if out['mpc_resolve'] else ''} at ADMM "
                f"iteration {out['iteration']}" if waiting else "with no solve under way")
        if node == self.names["plant"]:
            text += f", the plant at step {self.steps}"
        elif mpc and self.plan_solve > 0:
            text += (f"; the plant kept executing the last plan (solve {self.plan_solve}), at step "
                     f"{self.steps} when the graph was stopped")
        out["text"] = text
        return out

    def outstanding(self) -> bool:
        """A solve (or MPC re-solve) is under way: a request seen without its final Dual."""
        return any(s not in self.final for s in self.requests)

    def lost(self) -> str | None:
        """The node lost longest ago (its liveliness lease ran out and its signed signs of life
        stopped, its process exited, or it never became alive: :class:`~lca_ros.graph.liveliness.Watch`), or None."""
        return self.watch.first_lost()

    def awaited(self) -> str:
        """The node whose answer the graph is waiting for: a lost one, else the next in the
        protocol after the last message seen."""
        lost = self.lost()
        if lost is not None:
            return lost
        next_role = {"request": "dual", "dual": "planner", "reference": "tracker", "trajectory": "dual"}
        return self.names[next_role.get(self.last_kind, "plant")]


def first_solve(spec, col: Collector):
    """The :class:`~lca_ros.core.admm.SolveResult` of solve 1 as the graph computed it."""
    p = spec.problem
    K, t_end = col.final[1]
    ref, traj = col.refs[K], col.trajs[K]
    first = {}  # solve 1's Dual of each iteration 0..K, the first one received
    for m in col.duals[1]:
        if 0 <= m.iteration <= K:
            first.setdefault(int(m.iteration), m)
    duals = [first[k] for k in sorted(first)]
    d = duals[-1]
    x, u, gains = parse_trajectory(traj, p)
    r, a, _ = parse_reference(ref, p)
    v, w = parse_dual(d, p)
    hist = {"primal_residual": [m.primal_residual for m in duals[1:]],
            "dual_residual": [m.dual_residual for m in duals[1:]],
            "rho": [m.rho for m in duals[:-1]],
            "tracker_iterations": [int(m.tracker_iterations) for m in duals[1:]],
            "stop_reason": d.stop_reason}  # the dual node's own (lca_ros.core.result.stop_reason)
    return SolveResult(method="admm", x=x, u=u, r=r, a=a, v=v, w=w, converged=bool(d.converged), iterations=K,
                       oracle_calls=col.oracle.get(1, 0), primal_residual=d.primal_residual,
                       dual_residual=d.dual_residual, rho=d.rho, gains=gains,
                       wall_time_s=t_end - col.requests.get(1, t_end), history=hist)
