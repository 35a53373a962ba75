"""The r-update's closed forms: the unconstrained minimiser and its clip to axis-aligned bounds.

With no constraint on ``r`` at steps >= 1 the r-update (6a) is :func:`closed_form_r`; with
axis-aligned bounds and diagonal ``Q_t`` it separates per coordinate and its exact solution is
that minimiser clipped to the per-step bounds of :func:`axis_boxes`. Array operations only:
the fused loop traces them under ``jax.jit`` (``xp=jax.numpy``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["axis_boxes", "closed_form_r"]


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
