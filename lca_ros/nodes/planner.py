"""``/lca/planner``: the trajectory generation layer, paper eq. (6a), one ADMM iteration per Dual.

On ``Dual(s, k)`` with ``Trajectory(s, k)`` (``k = 0``: the tracker's initial iterate ``(x^0, u^0)``, the
rollout of the request's ``u_init``; messages are buffered by ``(solve_id, iteration)``)::

    (r, a) = planner.update(C x^k + v^k, rho^k, u^k + w^k, x0)  ->  Reference(s, k+1)

(the input from :func:`lca_ros.core.dual.planner_input`, as ``solve_admm``'s)

until ``Dual(s, k).converged`` or ``.finished``. Also publishes ``r`` as a Path on
``/lca/viz/reference_path`` and, latched, the constraint sets as markers on ``/lca/viz/constraints``
(:mod:`lca_ros.viz.markers`: at start,
 then around each solve's final plan). An infeasible planning problem is fatal (exit code 2).
"""

from __future__ import annotations

import time

import numpy as np

from ..core.dual import planner_input
from ..core.planner import InfeasiblePlanError, Planner
from ..core.result import initial_inputs
from ..graph.topics import TOPICS
from ..viz.markers import marker_array, scene
from .process import announce_ready, ready_checks
from .protocol import parse_dual, path_msg, positions, reference_msg, stamp_now
from .rejections import guarded
from .solver import ProblemCache, SolverNode

__all__ = ["PATH_PERIOD_S", "PlannerNode"]


PATH_PERIOD_S = 0.1  # the reference Path for viewers: 10 Hz during a solve


class PlannerNode(SolverNode):
    role = "planner"

    def __init__(self, spec, cache: ProblemCache, node) -> None:
        super().__init__(spec, cache, node)
        self._planners: dict = {}
        self.last_r, self.last_path_t = None, -np.inf
        self.pub_ref = node.publisher(TOPICS["reference"])
        self.pub_path = node.publisher(TOPICS["viz/reference_path"])
        self.pub_ready = node.publisher(TOPICS["ready"])
        self.sub_req = node.subscription(TOPICS["solve_request"], self.on_request)
        self.sub_dual = node.subscription(TOPICS["dual"], self.on_dual)
        self.sub_traj = node.subscription(TOPICS["trajectory"], self.on_trajectory)
        self.pub_markers = node.publisher(TOPICS["viz/constraints"])
        self.warm_up()
        self.publish_markers(spec.problem, None, log_skipped=True)
        entities = {"reference": self.pub_ref, "dual": self.sub_dual,
                    "trajectory": self.sub_traj, "solve_request": self.sub_req}
        announce_ready(node, self.pub_ready, ready_checks(node, self.role, entities), self.role)

    def warm_up(self) -> None:
        """Build the cvxpy problem and run the r-update twice (JIT compiles and first-call costs
        before the first request, not in its first iteration); the planner is pure."""
        p = self.spec.problem
        u = initial_inputs(p)
        y = np.tile(np.asarray(p.x0, dtype=float) @ np.asarray(p.C, dtype=float).T, (p.N + 1, 1))  # (no rollout)
        try:
            for shift in (0.0, 0.1):
                self.planner(None).update(y + shift, self.spec.options.rho, u if p.has_input_reference else None)
        except InfeasiblePlanError:
            pass  # the first request reports it

    def planner(self, key, start: int = 0, margin: float = 0.0):
        """The r-update of goal ``key``'s problem, advanced to original step ``start`` (shrinking
        horizon; 0: the problem as it is), its sets tightened by ``margin`` (0: as they are), built once."""
        if (key, start, margin) not in self._planners:
            base = self.cache.base(None if key is None else np.asarray(key))[1]
            problem = self.cache.advanced(key, base, start, margin) if start or margin else base
            self._planners[(key, start, margin)] = Planner(problem)
        return self._planners[(key, start, margin)]

    @guarded
    def on_dual(self, msg) -> None:
        v, w = parse_dual(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep(self.duals, msg, (v, w, msg))

    def advance(self) -> None:
        """Run every iteration whose inputs have arrived (eq. 6a)."""
        s = self.solve
        while s is not None and s.active:
            d = self.duals.get((s.solve_id, s.k))
            t = self.trajs.get((s.solve_id, s.k))  # k = 0: the tracker's initial iterate x^0, u^0
            if d is None or t is None:
                return
            v, w, msg = self.duals.pop((s.solve_id, s.k))
            self.trajs.pop((s.solve_id, s.k), None)
            s.x, s.u, _ = t
            if msg.converged or msg.finished:
                self.publish_path(s, final=True)
                self.publish_markers(s.problem, self.last_r)
                self.end(s)
                return
            p = s.problem
            y_r, y_a = planner_input(s.x @ np.asarray(p.C, dtype=float).T, v, s.u, w if p.has_input_reference else None)
            plan = self.planner(s.key, s.start, s.margin).update(y_r, msg.rho, y_a, s.x0)
            s.k += 1
            self.pub_ref.publish(reference_msg(s.solve_id, s.k, plan.r, plan.a, msg.rho))
            self.last_r = plan.r
            self.publish_path(s)

    def publish_path(self, s, final: bool = False) -> None:
        """The planned reference as a Path, at most every PATH_PERIOD_S (its serialisation costs
        more than the r-update itself) and always for the final plan."""
        now = time.monotonic()
        if self.last_r is not None and (final or now - self.last_path_t >= PATH_PERIOD_S):
            self.pub_path.publish(path_msg(positions(s.problem, self.last_r, reference=True)))
            self.last_path_t = now

    def publish_markers(self, problem, plan, log_skipped: bool = False) -> None:
        """The constraint sets as a MarkerArray, clipped to a view box around ``plan`` (latched)."""
        sc = scene(problem, plan)
        if log_skipped and sc.not_drawn:
            self.node.get_logger().info("constraint sets not drawn: " + "; ".join(sc.not_drawn))
        self.pub_markers.publish(marker_array(sc, stamp_now()))
