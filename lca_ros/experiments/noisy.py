"""The noisy linear row's closed loop (sec. 3.2): ``u_t = u^d_t - K_LQR (x_t - x^d_t)`` on the
noisy system, beside the open loop ``u_t = u^d_t`` under the same noise draw."""

from __future__ import annotations

import numpy as np

from ..core.stochastic import closed_loop_rollouts, lqr_gain, open_loop_rollouts

__all__ = ["noisy_closed_loop"]


def noisy_closed_loop(spec, result, seed: int, ic: int, n_rollouts: int = 1, stream: int = 0):
    """``(closed-loop states, open-loop states)``, each ``[n_rollouts, N+1, n]``, with
    ``K_LQR = lqr_gain(A, B, C^T Q_0 C, R)`` and the noise of ``default_rng([seed, ic, stream])``."""

    p = spec.problem
    C = np.asarray(p.C)
    K = lqr_gain(p.A, p.B, C.T @ np.asarray(p.Q[0]) @ C, p.R)
    s = [int(seed), int(ic), int(stream)]
    xc, _ = closed_loop_rollouts(p.A, p.B, p.H, result.x, result.u, K, n_rollouts, seed=s)
    xo, _ = open_loop_rollouts(p.A, p.B, p.H, result.x, result.u, n_rollouts, seed=s)
    return xc, xo
