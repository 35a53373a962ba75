"""Many initial states in one compiled call: ADMM and the iLQR baseline, batched over ``x0``.

ADMM runs the fused loop of :mod:`.fused` under ``jax.vmap`` (each start stops at its own
convergence or stall: the loop body is masked), the baseline its compiled iLQR under
``jax.vmap``; every other input (costs, constraints, options, initial guess) is the problem's,
shared by all starts. Per start the answer is its single solve's (the same iterations, states
equal to rounding). What the fused loop does not cover (the exact LQR tracker of linear2d, a
planner that needs a QP solver: obstacles, general polytopes) is solved start by start, and
:func:`sequential_reason` says why.

This module imports :mod:`lca_ros.core` only (JAX and NumPy; no cvxpy, no middleware) on the
batched path, so it runs wherever JAX does, a GPU included.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np

from . import fused
from .admm import ADMMOptions, SolveResult, solve_admm
from .problem import Problem
from .result import from_ilqr
from .tracker.ilqr import solve_ilqr_baseline_batch

__all__ = ["check_starts", "sequential_reason", "solve_admm_batch", "solve_ilqr_batch"]


def check_starts(problem: Problem, x0s) -> np.ndarray:
    """``x0s`` as a float array ``[B, n]`` (one start ``[n]`` becomes ``[1, n]``); ValueError
    naming the shape otherwise."""
    x = np.asarray(x0s, dtype=float)
    if x.ndim == 1 and x.shape[0] == problem.n:
        x = x[None]
    if x.ndim != 2 or x.shape[0] < 1 or x.shape[1] != problem.n:
        raise ValueError(f"the starts have shape {x.shape}, expected (B, {problem.n}) with B >= 1: "
                         f"the {problem.name} state is {problem.n}-D")
    if not np.all(np.isfinite(x)):
        raise ValueError("the starts must be finite numbers")
    return x


def sequential_reason(problem: Problem, options: ADMMOptions, method: str = "admm") -> str | None:
    """None when ``method`` on ``problem`` runs batched; otherwise why it runs start by start."""
    if method == "ilqr":
        return None
    if not options.fused:
        return "fused=false asks for the layered loop"
    if fused.eligible(problem):
        return None
    if problem.is_linear and problem.full_order:
        return "the exact LQR tracker runs layer by layer"
    return "the planner needs a QP solver (obstacles or general constraints) and runs layer by layer"


def solve_admm_batch(problem: Problem, options: ADMMOptions, x0s, *, u_init=None, dual_start=None,
                     note: Callable[[str], None] | None = None) -> list[SolveResult]:
    """ADMM from each start of ``x0s: [B, n]``: one :class:`SolveResult` per start.

    Batched (one compiled call per ``B``) where the fused loop applies; otherwise the layered
    loop start by start, and ``note`` (if given) is called once with the reason."""
    x0s = check_starts(problem, x0s)
    reason = sequential_reason(problem, options)
    if reason is None:
        return fused.solve_fused_batch(problem, options, x0s, u_init=u_init, dual_start=dual_start)
    if note is not None:
        note(f"{problem.name}: {len(x0s)} start(s) solved one by one ({reason})")
    return [solve_admm(problem.replace(x0=x0), options, u_init=u_init, dual_start=dual_start) for x0 in x0s]


def solve_ilqr_batch(problem: Problem, x0s, max_iters: int = 200, *, u_init=None) -> list[SolveResult]:
    """The standalone iLQR baseline (eq. 1) from each start of ``x0s``, in one compiled call."""

    x0s = check_starts(problem, x0s)
    start = time.perf_counter()
    out = solve_ilqr_baseline_batch(problem, x0s, max_iters=max_iters, u_init=u_init)
    wall = (time.perf_counter() - start) / len(x0s)
    return [from_ilqr(problem, res, wall) for res in out]
