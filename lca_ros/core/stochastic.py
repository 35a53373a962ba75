r"""Stochastic linear systems with process noise (paper sec. 3.2, eqs. 15-18).

The plant is ``x_{t+1} = A x_t + B u_t + H w_t`` with ``w_t ~ N(0, I)`` i.i.d. (eq. 15). By
superposition (eq. 17) ``x = x^d + x^s``, ``u = u^d + u^s`` with the deterministic part
``x^d_{t+1} = A x^d_t + B u^d_t`` (``x^d_0 = xi``) solved by ADMM exactly as in the
deterministic case, and the zero-mean part ``x^s_{t+1} = A x^s_t + B u^s_t + H w_t``
(``x^s_0 = 0``) controlled by the stationary LQR law ``u^s_t = -K_LQR x^s_t`` for the cost
matrices ``(C_x, R)`` (eq. 18 and the text after it). The applied input is therefore::

    u_t = u^d_t - K_LQR (x_t - x^d_t),

and the deviation ``x^s = x - x^d`` has zero mean and covariance::

    Sigma_{t+1} = (A - B K) Sigma_t (A - B K)^T + H H^T,   Sigma_0 = 0 (x_0 = xi is known).

For a quadratic state cost the expected cost splits as
``E C(x, u) = C(x^d, u^d) + sum_t tr(Q_t Sigma_t) + sum_t tr(R K Sigma_t K^T)`` (closed loop).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from .problem import Problem

__all__ = [
    "lqr_gain",
    "propagate_covariance",
    "closed_loop_rollouts",
    "open_loop_rollouts",
    "expected_cost",
]


def lqr_gain(A: np.ndarray, B: np.ndarray, Qx: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Stationary LQR gain ``K_LQR: [m, n]`` for ``u^s = -K_LQR x^s`` (paper sec. 3.2).

    ``P = DARE(A, B, Qx, R)`` (``scipy.linalg.solve_discrete_are``) and
    ``K = (R + B^T P B)^{-1} B^T P A``.
    """
    A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    Qx, R = np.asarray(Qx, dtype=float), np.asarray(R, dtype=float)
    P = scipy.linalg.solve_discrete_are(A, B, Qx, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


def propagate_covariance(
    A: np.ndarray, B: np.ndarray, K: np.ndarray, H: np.ndarray, N: int, Sigma0: np.ndarray | float = 0.0
) -> np.ndarray:
    """Covariance of ``x^s`` under ``u^s = -K x^s``: ``Sigma: [N+1, n, n]``.

    ``Sigma_{t+1} = (A - B K) Sigma_t (A - B K)^T + H H^T``; ``Sigma0`` a matrix or a scalar
    (times the identity; the default ``0``: the initial state is known).
    """
    A, B, K, H = (np.asarray(M, dtype=float) for M in (A, B, K, H))
    n = A.shape[0]
    Acl = A - B @ K
    W = H @ H.T
    Sigma = np.empty((N + 1, n, n))
    S0 = np.asarray(Sigma0, dtype=float)
    Sigma[0] = S0 * np.eye(n) if S0.ndim == 0 else S0
    for t in range(N):
        S = Acl @ Sigma[t] @ Acl.T + W
        Sigma[t + 1] = 0.5 * (S + S.T)
    return Sigma


def _rollouts(A, B, H, x_nominal, u_nominal, K, n_rollouts, seed):
    A, B, H = (np.asarray(M, dtype=float) for M in (A, B, H))
    xd = np.asarray(x_nominal, dtype=float)
    ud = np.asarray(u_nominal, dtype=float)
    N, m = ud.shape
    n = xd.shape[1]
    if xd.shape[0] != N + 1:
        raise ValueError(f"x_nominal has {xd.shape[0]} steps, expected N+1 = {N + 1}")
    rng = np.random.default_rng(seed)
    noise = rng.standard_normal((N, int(n_rollouts), H.shape[1]))
    x = np.empty((int(n_rollouts), N + 1, n))
    u = np.empty((int(n_rollouts), N, m))
    x[:, 0] = xd[0]
    for t in range(N):
        ut = np.broadcast_to(ud[t], (int(n_rollouts), m))
        if K is not None:
            ut = ut - (x[:, t] - xd[t]) @ K.T
        u[:, t] = ut
        x[:, t + 1] = x[:, t] @ A.T + ut @ B.T + noise[t] @ H.T
    return x, u


def closed_loop_rollouts(
    A: np.ndarray,
    B: np.ndarray,
    H: np.ndarray,
    x_nominal: np.ndarray,
    u_nominal: np.ndarray,
    K_LQR: np.ndarray,
    n_rollouts: int,
    seed: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Monte-Carlo rollouts of the 2DOF stochastic law (paper eqs. 15-18).

    ``u_t = u^d_t - K_LQR (x_t - x^d_t)``, ``x_{t+1} = A x_t + B u_t + H w_t``, ``x_0 = x^d_0``,
    ``w_t ~ N(0, I)`` drawn from ``numpy.random.default_rng(seed)`` (the same seed gives the same
    noise as :func:`open_loop_rollouts`, for a paired comparison).

    Returns ``x: [n_rollouts, N+1, n]``, ``u: [n_rollouts, N, m]``.
    """
    return _rollouts(A, B, H, x_nominal, u_nominal, np.asarray(K_LQR, dtype=float), n_rollouts, seed)


def open_loop_rollouts(
    A: np.ndarray,
    B: np.ndarray,
    H: np.ndarray,
    x_nominal: np.ndarray,
    u_nominal: np.ndarray,
    n_rollouts: int,
    seed: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Monte-Carlo rollouts applying the nominal inputs only: ``u_t = u^d_t`` (no feedback).

    Same noise stream as :func:`closed_loop_rollouts` for the same ``seed``. Returns
    ``x: [n_rollouts, N+1, n]``, ``u: [n_rollouts, N, m]``.
    """
    return _rollouts(A, B, H, x_nominal, u_nominal, None, n_rollouts, seed)


def expected_cost(problem: Problem, xs: np.ndarray, us: np.ndarray) -> float:
    """Monte-Carlo estimate of ``E[C_x(C x) + C_u(u)]``: the mean of ``problem.cost`` (eq. 16)."""
    xs, us = np.asarray(xs), np.asarray(us)
    if xs.shape[0] != us.shape[0]:
        raise ValueError(f"{xs.shape[0]} state rollouts but {us.shape[0]} input rollouts")
    return float(np.mean([problem.cost(x, u) for x, u in zip(xs, us)]))
