"""The r-update's closed forms: the unconstrained minimiser and its clip to axis-aligned bounds.

With no constraint on ``r`` at steps >= 1 the r-update (6a) is :func:`closed_form_r`; with
axis-aligned bounds and diagonal ``Q_t`` it separates per coordinate and its exact solution is
that minimiser clipped to the per-step bounds of :func:`axis_boxes`. Array operations only:
the fused loop traces them under ``jax.jit`` (``xp=jax.numpy``).

Whether the r-update has a closed form is decided once, here (:func:`closed_form_bounds`), for
both the layered planner (:class:`~.qp.Planner`) and the fused loop (:mod:`lca_ros.core.fused`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["axis_boxes", "closed_form_bounds", "closed_form_r", "step_sets"]


def closed_form_r(Q, goal_ref, y, rho, r0, xp=np):
    """Unconstrained minimiser: ``r_t = (2 Q_t + rho I)^{-1} (2 Q_t g_t + rho y_t)``, ``r_0 = r0``.

    ``Q: [N+1, q, q]``, ``goal_ref, y: [N+1, q]``, ``rho > 0`` scalar (may be traced),
    ``r0: [q]``. Array ops only, so ``xp=jax.numpy`` traces under ``jax.jit``.
    """
    Q = xp.asarray(Q)
    g = xp.asarray(goal_ref)
    y = xp.asarray(y)
    q = Q.shape[-1]
    Q1 = Q[1:]
    lhs = 2.0 * Q1 + rho * xp.eye(q, dtype=Q1.dtype)
    rhs = 2.0 * xp.einsum("tij,tj->ti", Q1, g[1:]) + rho * y[1:]
    r1 = xp.linalg.solve(lhs, rhs[..., None])[..., 0]
    r0 = xp.reshape(xp.asarray(r0, dtype=r1.dtype), (1, q))
    return xp.concatenate([r0, r1], axis=0)


def axis_boxes(cons, Q, N: int, q: int):
    """Per-step bounds ``(lo, hi)``, each ``[N, q]`` for steps 1..N, when every constraint row is
    ``+-e_i`` and every ``Q_t`` diagonal; ``None`` otherwise."""
    if not cons:
        return None
    Qs = np.asarray(Q)[1:]
    if np.any(np.abs(Qs - np.einsum("tii->ti", Qs)[:, :, None] * np.eye(q)) > 0):
        return None
    lo, hi = np.full((N, q), -np.inf), np.full((N, q), np.inf)
    for c, steps in cons:
        G, h = np.asarray(c.G, dtype=float), np.asarray(c.h, dtype=float)
        for row, bound in zip(G, h):
            nz = np.flatnonzero(row)
            if len(nz) != 1:
                return None
            i, coef = nz[0], row[nz[0]]
            for t in steps:
                if coef > 0:
                    hi[t - 1, i] = min(hi[t - 1, i], bound / coef)
                else:
                    lo[t - 1, i] = max(lo[t - 1, i], bound / coef)
    return lo, hi


def step_sets(problem):
    """``[(constraint, its steps >= 1)]`` of the problem's state constraints that act past step 0
    (``r_0 = C x0`` is pinned: a set at step 0 only is no constraint of the r-update)."""
    cons = [(c, tuple(sorted(s for s in set(c.steps) if s >= 1))) for c in problem.state_constraints]
    return [(c, s) for c, s in cons if s]


def closed_form_bounds(problem):
    """The closed-form eligibility rule: ``(lo, hi)``, each ``[N, q]`` for steps ``1..N``, of the
    (clipped) closed-form r-update (``+-inf`` where unbounded; every bound infinite without a
    state constraint), or None where the r-update needs a solver: obstacles, a constraint row that
    is not an axis bound, a non-diagonal ``Q_t``, or crossing bounds (the solver then names the
    infeasible sets)."""
    N, q = problem.N, problem.q
    if problem.obstacles:
        return None
    cons = step_sets(problem)
    if not cons:
        return np.full((N, q), -np.inf), np.full((N, q), np.inf)
    box = axis_boxes(cons, np.asarray(problem.Q, dtype=float), N=N, q=q)
    if box is None or not np.all(box[0] <= box[1]):
        return None
    return box
