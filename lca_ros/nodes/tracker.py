"""``/lca/tracker``: the feedback control layer, paper eq. (6b), one ADMM iteration per Reference.

On ``Reference(s, k)`` once ``Dual(s, k-1)`` is also held (buffered by ``(solve_id, iteration)``)::

    (x, u, gains) = relaxed_track(tracker, relax_at(relax, k), x0, r^k, a^k, v^{k-1}, w^{k-1}, rho, C x^{k-1}, u^{k-1})
                                                                    ->  Trajectory(s, k)

(:func:`lca_ros.core.admm.relaxed_track`, as ``solve_admm``: the tracker's target is the
over-relaxed ``h = relax r^k + (1 - relax) C x^{k-1}`` from ``k = 2`` on; linear gains are rewritten for ``r^k``)

Parameters: ``tracker_iters``, ``tracker_tol`` (the ADMM options it owns, :mod:`.params`), from
the next solve on. On ``SolveRequest(s)`` it rolls ``u^0`` out (``initial_guess``) and publishes the initial
iterate ``(x^0, u^0)`` as ``Trajectory(s, 0)`` (no gains), which the planner and the dual start from: the
dynamics (JAX) are this node's and the plant's only. The tracker is
:func:`lca_ros.core.admm.make_tracker`'s: exact LQR (gains ``lqr_2dof``) or iLQR (``ilqr``).
"""

from __future__ import annotations

import numpy as np

from ..core.admm import make_tracker, relaxed_track
from ..core.dual import relax_at
from ..core.rollout import initial_guess
from ..graph.topics import TOPICS
from .params import validator, with_params
from .process import announce_ready, ready_checks
from .protocol import initial_trajectory_msg, parse_dual, parse_reference, trajectory_msg
from .rejections import guarded
from .solver import ProblemCache, SolverNode

__all__ = ["TrackerNode"]


class TrackerNode(SolverNode):
    role = "tracker"
    first_iteration = 1

    def __init__(self, spec, cache: ProblemCache, node) -> None:
        super().__init__(spec, cache, node)
        self._trackers: dict = {}
        node.add_validator(validator(node, self.role, spec.options))
        self.options = with_params(spec.options, node, self.role)
        self.pub_traj = node.publisher(TOPICS["trajectory"])
        self.pub_ready = node.publisher(TOPICS["ready"])
        self.sub_req = node.subscription(TOPICS["solve_request"], self.on_request)
        self.sub_ref = node.subscription(TOPICS["reference"], self.on_reference)
        self.sub_dual = node.subscription(TOPICS["dual"], self.on_dual)
        self.warm_up()
        entities = {"trajectory": self.pub_traj, "reference": self.sub_ref,
                    "dual": self.sub_dual, "solve_request": self.sub_req}
        announce_ready(node, self.pub_ready, ready_checks(node, self.role, entities), self.role)

    def tracker(self, key):
        """The tracker of goal ``key`` with the current ``tracker_iters`` / ``tracker_tol``."""
        options = self.options
        cache_key = (key, options.tracker_iters, options.tracker_tol)
        if cache_key not in self._trackers:
            self._trackers[cache_key] = make_tracker(self.cache.base(None if key is None else np.asarray(key))[1],
                                                     options)
        return self._trackers[cache_key]

    def warm_up(self) -> None:
        """Compile (JIT) before the first solve; the trackers are pure, so nothing changes. The
        second call's reference is off the rollout, so iLQR iterates (its first iteration would
        otherwise load kernels in the solve's first iteration)."""
        p = self.spec.problem
        x, u = initial_guess(p)
        use_a = p.has_input_reference
        r = x @ np.asarray(p.C, dtype=float).T
        for shift in (0.0, 0.1):
            self.tracker(None).track(np.asarray(p.x0, dtype=float), r + shift, np.zeros((p.N + 1, p.q)),
                                     float(self.spec.options.rho), u if use_a else None,
                                     np.zeros_like(u) if use_a else None, u_init=u)

    def initial_iterate(self, problem, u_init):
        """``(x^0, u^0)`` as ``solve_admm``'s (:func:`~lca_ros.core.rollout.initial_guess`): the rollout is
        this node's, the one layer with the dynamics (published as Trajectory(s, 0) when the solve starts)."""
        return initial_guess(problem, u_init)

    def started(self, s, msg) -> None:
        self.options = with_params(self.spec.options, self.node, self.role)  # as set now
        self.pub_traj.publish(initial_trajectory_msg(s.solve_id, s.x, s.u))  # x^0, u^0: the planner's, the dual's
        self.advance()

    @guarded
    def on_reference(self, msg) -> None:
        ref = parse_reference(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep(self.refs, msg, ref)

    @guarded
    def on_dual(self, msg) -> None:
        v, w = parse_dual(msg, self.spec.problem)
        if self.in_window(msg):
            self.keep(self.duals, msg, (v, w, msg.converged or msg.finished))

    def advance(self) -> None:
        """Track every reference whose dual has arrived (eq. 6b); ``s.k`` is the next iteration."""
        s = self.solve
        while s is not None and s.active:
            ref = self.refs.get((s.solve_id, s.k))
            dual = self.duals.get((s.solve_id, s.k - 1))
            if dual is not None and dual[2]:  # the solve ended at iteration k-1
                self.end(s)
                return
            if ref is None or dual is None:
                return
            del self.refs[(s.solve_id, s.k)], self.duals[(s.solve_id, s.k - 1)]
            (r, a, rho), (v, w, _) = ref, dual
            track = relaxed_track(self.tracker(s.key), relax_at(self.spec.options.relax, s.k), s.x0, r, a, v, w, rho,
                                  s.x @ np.asarray(s.problem.C, dtype=float).T, s.u)
            s.x, s.u = np.asarray(track.x), np.asarray(track.u)
            self.pub_traj.publish(trajectory_msg(s.solve_id, s.k, track))
            s.k += 1
