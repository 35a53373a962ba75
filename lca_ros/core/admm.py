"""The ADMM loop that composes the three layers, paper eq. (6), and records its history.

One iteration ``k -> k+1``::
    (r, a)  = planner.update(C x^k + v^k, rho, u^k + w^k)        # trajectory generation (6a)
    (h, h_a) = (alpha r + (1 - alpha) C x^k, alpha a + (1 - alpha) u^k)   # over-relaxation
    (x, u)  = tracker.track(x0, h, v^k, rho, h_a, w^k, u_init=u^k) # feedback control     (6b)
                                                                   # (linear gains rebased to r)
    (v, w)  = dual.step(C x, r, u, a)                              # coordination        (6c)

with ``alpha = options.relax`` from the second iteration on (``alpha = 1`` in the first:
:func:`~.dual.relax_at`; Boyd et al. 2011, sec. 3.4.3; derivation in :mod:`.dual`; the dual
layer forms the same ``h`` itself from the ``C x^k`` it saw last). ``alpha = 1`` is the paper's loop.

Initialisation: ``u^0 = u_ref`` (or a warm start), ``x^0`` its rollout, ``v^0 = w^0 = 0``.

Termination, in this order:

1. both residuals ``<= tol`` (see :mod:`.dual`): ``converged = True``;
2. stalled (only with constraint sets): the primal residual made no progress for
   ``stall_iters`` iterations (the constraints are incompatible with the dynamics from this
   initial state): ``converged =
   False``, ``history["stop_reason"] = "stalled"``;
3. non-finite residuals (the iterates diverged): ``converged = False``, ``stop_reason = "non_finite"``;
4. ``max_iters`` iterations done: ``converged = False`` (no exception; the answer is returned).

(:func:`~.dual.continues`; the graph's dual node adds a request's deadline, :func:`~.dual.past_deadline`.)

``oracle_calls`` is the paper's count, ``sum_k (1 + i_k)`` (:func:`~.dual.oracle_count`) with ``i_k``
the tracker iterations (1 for the exact linear solve). The node graph runs the same three layer
objects, one per process.
"""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from . import fused
from .dual import continues, make_dual_layer, oracle_count, planner_input, relax_at, relaxed
from .options import VARIANTS, ADMMOptions, stall_iters
from .planner import Planner
from .problem import Problem
from .result import DualStart, SolveResult, from_ilqr, shift_plan, stop_reason
from .rollout import initial_guess
from .tracker import LinearGains, TrackResult
from .tracker.ilqr import ILQRTracker, solve_ilqr_baseline
from .tracker.lqr import LQRTracker, rebase_2dof

__all__ = ["VARIANTS", "ADMMOptions", "DualStart", "SolveResult", "initial_guess", "make_dual_layer", "make_tracker",
           "relaxed_target", "relaxed_track", "shift_plan", "solve_admm", "solve_ilqr", "stall_iters",
           "stop_reason"]


DEFAULT_OPTIONS = ADMMOptions()


def make_tracker(problem: Problem, options: ADMMOptions):
    """The exact LQR tracker for linear systems, iLQR otherwise."""
    if problem.is_linear and problem.full_order:
        return LQRTracker(problem)

    return ILQRTracker(problem, max_iters=int(options.tracker_iters), tol=float(options.tracker_tol))


def relaxed_target(alpha, r, a, Cx, u):
    """The tracker's over-relaxed reference ``(h, h_a) = (alpha r + (1 - alpha) C x^k, alpha a +
    (1 - alpha) u^k)`` from the plan ``(r, a)`` and the previous iterate (``h_a`` None without
    ``a``); the same code in the layered loop and the tracker node, so the graph matches bit for bit."""
    h = relaxed(float(alpha), np.asarray(r, dtype=float), np.asarray(Cx, dtype=float))
    h_a = None if a is None else relaxed(float(alpha), np.asarray(a, dtype=float), np.asarray(u, dtype=float))
    return h, h_a


def relaxed_track(tracker, alpha, x0, r, a, v, w, rho, Cx, u) -> TrackResult:
    """The (x, u)-update (6b) toward the over-relaxed reference (:func:`relaxed_target`), warm
    from ``u = u^k``. A linear tracker's 2DOF gains are then rewritten for ``r`` (the reference
    every consumer is given, :func:`~.tracker.lqr.rebase_2dof`): the same law, so the plant
    still retraces ``x``. The layered loop and the tracker node both call this."""
    h, h_a = relaxed_target(alpha, r, a, Cx, u)
    track = tracker.track(x0, h, v, rho, h_a, w, u_init=u)
    if float(alpha) != 1.0 and isinstance(track.gains, LinearGains):
        track = replace(track, gains=rebase_2dof(track.gains, h, r))
    return track


def solve_admm(problem: Problem, options: ADMMOptions = DEFAULT_OPTIONS, *, u_init=None,
               dual_start: DualStart | None = None, planner: Planner | None = None, tracker=None,
               callback=None) -> SolveResult:
    """Solve ``problem`` by ADMM, layer by layer (eq. 6). ``callback(k, dual_update)`` per iteration.

    ``u_init`` and ``dual_start`` warm-start the primal and dual iterates (receding horizon).
    ``planner`` / ``tracker`` may be passed in to reuse what they built (cvxpy problem, jit).
    With ``options.fused`` (default) and a closed-form planner with an iLQR tracker, the loop
    runs as one jit (:mod:`.fused`), unless layer objects or a callback are passed in.
    """
    if options.fused and planner is None and tracker is None and callback is None and fused.eligible(problem):
        return fused.solve_fused(problem, options, u_init=u_init, dual_start=dual_start)
    start = time.perf_counter()
    C = np.asarray(problem.C, dtype=float)
    planner = planner or Planner(problem)
    tracker = tracker or make_tracker(problem, options)
    x, u = initial_guess(problem, u_init)
    use_a = problem.has_input_reference
    dual = make_dual_layer(problem, options, x, u, dual_start)
    hist = {"primal_residual": [], "dual_residual": [], "rho": [], "tracker_iterations": []}
    oracle_calls, converged, k = 0, False, 0
    plan = track = upd = None
    for k in range(1, int(options.max_iters) + 1):
        rho = dual.rho
        Cx = x @ C.T
        y_r, y_a = planner_input(Cx, dual.v, u, dual.w if use_a else None)
        plan = planner.update(y_r, rho, y_a)
        track = relaxed_track(tracker, relax_at(options.relax, k), problem.x0, plan.r, plan.a, dual.v, dual.w, rho, Cx,
                              u)
        x, u = track.x, track.u
        upd = dual.step(x @ C.T, plan.r, u, plan.a)
        oracle_calls = oracle_count(oracle_calls, int(track.iterations))
        hist["primal_residual"].append(upd.primal_residual)
        hist["dual_residual"].append(upd.dual_residual)
        hist["rho"].append(rho)
        hist["tracker_iterations"].append(int(track.iterations))
        if callback is not None:
            callback(k, upd)
        converged = upd.converged
        if not continues(k, options.max_iters, upd.converged, upd.stalled, upd.non_finite):
            break
    hist["stop_reason"] = stop_reason(converged, upd.stalled, upd.non_finite)
    return SolveResult(
        method="admm", x=x, u=u, r=plan.r, a=plan.a, v=dual.v, w=dual.w, converged=converged,
        iterations=k, oracle_calls=oracle_calls, primal_residual=upd.primal_residual,
        dual_residual=upd.dual_residual, rho=upd.rho, gains=track.gains,
        wall_time_s=time.perf_counter() - start, history=hist,
    )


def solve_ilqr(problem: Problem, max_iters: int = 200, *, u_init=None) -> SolveResult:
    """The paper's baseline: standalone iLQR on the original objective (eq. 1)."""

    start = time.perf_counter()
    res = solve_ilqr_baseline(problem, max_iters=max_iters, u_init=u_init)
    return from_ilqr(problem, res, time.perf_counter() - start)
