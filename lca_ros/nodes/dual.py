"""``/lca/dual``: the coordination layer, paper eq. (6c), one ADMM iteration per Trajectory.

Parameters (ROS, the ADMM options it owns, :mod:`.params`): ``rho``, ``tol``, ``max_iters`` and the
rho rule's settings; a change applies from the next solve. On ``SolveRequest(s)`` it builds the
:class:`~lca_ros.core.dual.DualLayer` as :func:`~lca_ros.core.admm.solve_admm` does
(:func:`~lca_ros.core.dual.make_dual_layer`) and publishes ``Dual(s, 0)``; the layer's ``C x^0`` comes with
the tracker's initial iterate ``Trajectory(s, 0)`` (:meth:`~lca_ros.core.dual.DualLayer.begin`: the dynamics
are the tracker's, this node loads no JAX); a ``warm_start`` request (an MPC re-solve) starts from the previous
solve's ``v``, ``w``, ``rho`` advanced by ``shift`` steps (with a ``start_step``, shrinking horizon:
every multiplier moves with its original step, :func:`~lca_ros.core.shrinking.shifted_duals`); a
``rho`` parameter set since the previous solve started replaces that rho, with the scaled duals
rescaled so that the unscaled ``y = rho v`` stay (``v *= rho_old / rho_new``, the same for ``w``).
On ``Trajectory(s, k)`` and ``Reference(s, k)`` (buffered by ``(solve_id, iteration)``)::

    (v, w, rho, residuals, converged) = dual.step(C x^k, r^k, u^k, a^k)  ->  Dual(s, k)

with ``finished = (k == max_iters or stalled or non-finite residuals)`` (as ``solve_admm`` stops:
:func:`~lca_ros.core.dual.finished`, the deadline :func:`~lca_ros.core.dual.past_deadline`),
``max_iters`` lowered to the request's ``max_iterations`` where it sets one, ``tol`` the request's
where it sets one, and with a request ``deadline`` also finished when another iteration as long as
this one would end after it (the last Dual's ``stop_reason`` says which:
:func:`~lca_ros.core.result.stop_reason`); the solve ends at a converged or finished Dual, after
which the node republishes that iteration's Reference and Trajectory, unchanged, on the latched
``/lca/solution/reference`` and ``/lca/solution/trajectory``: the plant, the launcher and any user
read the answer there instead of every iteration's messages.
Each Dual also carries its Trajectory's ``tracker_iterations`` and the solve's ``oracle_calls`` so far.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..core.dual import DualLayer, finished, initial_reference, make_dual_layer, oracle_count, past_deadline
from ..core.result import DualStart, stop_reason
from ..core.shrinking import shifted_duals
from ..graph.topics import TOPICS
from .params import validator, with_params
from .process import announce_ready, ready_checks
from .protocol import dual_msg, parse_reference
from .rejections import guarded
from .solver import ProblemCache, SolverNode

__all__ = ["DualNode"]


class DualNode(SolverNode):
    role = "dual"
    first_iteration = 1

    def __init__(self, spec, cache: ProblemCache, node) -> None:
        super().__init__(spec, cache, node)
        self.layer: DualLayer | None = None
        self.rho_set = spec.options.rho  # the rho parameter when the last solve started
        self.oracle_calls = 0  # the solve's oracle count so far (core.dual.oracle_count)
        self.max_iters = int(spec.options.max_iters)  # the solve's iteration limit (the request's, if lower)
        self.deadline: float | None = None  # the solve's deadline (wall clock), None: none
        self.t_iteration = 0.0  # wall clock of the solve's last Dual
        self.last: dict = {}  # the last solve's outcome, for /diagnostics
        node.add_validator(validator(node, self.role, spec.options))
        self.pub_dual = node.publisher(TOPICS["dual"])
        self.pub_solution_ref = node.publisher(TOPICS["solution/reference"])
        self.pub_solution_traj = node.publisher(TOPICS["solution/trajectory"])
        self.pub_ready = node.publisher(TOPICS["ready"])
        self.sub_req = node.subscription(TOPICS["solve_request"], self.on_request)
        self.sub_ref = node.subscription(TOPICS["reference"], self.on_reference)
        self.sub_traj = node.subscription(TOPICS["trajectory"], self.on_trajectory)
        entities = {"dual": self.pub_dual, "reference": self.sub_ref,
                    "trajectory": self.sub_traj, "solve_request": self.sub_req}
        announce_ready(node, self.pub_ready, ready_checks(node, self.role, entities), self.role)

    def started(self, s, msg) -> None:
        """A solve starts: its dual layer (warm-started from the previous solve's when asked) and Dual(s, 0);
        the layer's ``C x^0`` once the tracker's Trajectory(s, 0) is in (:meth:`advance`)."""
        prev = self.layer
        p, start = s.problem, None
        options = with_params(self.spec.options, self.node, self.role)  # as set now
        if msg.tol > 0:  # this request's tolerance (a Solve goal's)
            options = dataclasses.replace(options, tol=float(msg.tol))
        if msg.warm_start and prev is not None and prev.v.shape == (p.N + 1, p.q):
            start = DualStart(prev.v, prev.w, prev.rho)
            if options.rho != self.rho_set:  # rho set since the last solve: it starts there, y = rho v kept
                start = start.with_rho(options.rho)
            # shrinking horizon: each multiplier stays at its original step; receding: v_N stays last
            start = shifted_duals(start, msg.shift) if s.start else start.shifted(msg.shift)
        self.rho_set = options.rho
        self.layer = L = make_dual_layer(p, options, None, s.u, start)  # C x^0: the tracker's, Trajectory(s, 0)
        self.oracle_calls = 0
        self.max_iters = int(options.max_iters)
        if msg.max_iterations:
            self.max_iters = min(self.max_iters, int(msg.max_iterations))
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec  # wall clock, as make_header
        self.deadline = stamp + float(msg.deadline) if msg.deadline > 0 else None
        self.t_iteration = time.time()
        self.pub_dual.publish(dual_msg(self.current, 0, L.v, L.w, L.rho))
        self.advance()

    def health(self):
        h = super().health()
        h.values.update(self.last)
        return h

    @guarded
    def on_reference(self, msg) -> None:
        r, a, _ = parse_reference(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep(self.refs, msg, (r, a, msg))

    def advance(self) -> None:
        """Dual-update every iteration whose reference and trajectory have arrived (eq. 6c)."""
        s = self.solve
        if s is not None and s.active and self.layer.awaiting:  # C x^0: the tracker's Trajectory(s, 0)
            if (s.solve_id, 0) not in self.trajs:
                return
            s.x, s.u, _ = self.trajs.pop((s.solve_id, 0))
            self.layer.begin(*initial_reference(s.problem, s.x, s.u))
        while s is not None and s.active:
            key = (s.solve_id, s.k)
            if key not in self.refs or key not in self.trajs:
                return
            (r, a, ref_msg), (x, u, traj_msg) = self.refs.pop(key), self.trajs.pop(key)
            C = np.asarray(s.problem.C, dtype=float)
            upd = self.layer.step(x @ C.T, r, u, a)
            now = time.time()
            late = past_deadline(now, self.t_iteration, self.deadline)
            done = bool(finished(s.k, self.max_iters, upd.stalled, upd.non_finite, late))
            why = stop_reason(upd.converged, upd.stalled, upd.non_finite, late) if upd.converged or done else ""
            self.t_iteration = now
            self.oracle_calls = oracle_count(self.oracle_calls, int(traj_msg.tracker_iterations))
            self.pub_dual.publish(dual_msg(s.solve_id, s.k, upd.v, upd.w, upd.rho, upd.primal_residual,
                                             upd.dual_residual, upd.converged, done,
                                             traj_msg.tracker_iterations, self.oracle_calls, why))
            s.k += 1
            if upd.converged or done:
                self.last = {"last_solve": s.solve_id, "last_iterations": s.k - 1, "last_stop_reason": why,
                             "last_primal_residual": upd.primal_residual, "last_dual_residual": upd.dual_residual,
                             "last_rho": upd.rho}
                self.pub_solution_ref.publish(ref_msg)
                self.pub_solution_traj.publish(traj_msg)
                self.end(s)
