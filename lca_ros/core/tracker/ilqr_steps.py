"""The pieces of iLQR, each pure and traceable: rollouts, the tracking cost and its exact
derivatives, the linearised dynamics, the backward pass (a time-varying LQR step) and the
line search; with the option and shape checks the solver shares. Notation: :mod:`.ilqr`.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

__all__ = ["DEFAULTS", "check_max_iters", "check_options", "line_search", "linearize", "lqr_backward", "quadratize",
           "rollout", "shape_error", "tracking_cost", "as_step"]

DEFAULTS: dict = {
    "tol": 1e-6,  # relative cost decrease that counts as converged
    "atol": 1e-12,  # absolute floor of that test (a cost that reaches 0)
    "reg_init": 0.0,  # initial Levenberg-Marquardt term mu
    "reg_min": 1e-6,  # smallest non-zero mu; below it mu drops to 0
    "reg_max": 1e10,  # no decrease at this mu ends the solve
    "reg_factor": 10.0,  # mu *= factor on failure, /= factor on success
    "alphas": tuple(0.5**i for i in range(10)),  # line-search step sizes 1, 0.5, ..., 2^-9
    "unroll": 1,  # lax.scan unroll of the rollouts and the backward pass
}
"""Default options of :func:`ilqr_solve` (one registry; :class:`ILQR` takes the same keys)."""

STATUS = {0: "converged", 1: "max_iters", 2: "no_decrease"}
"""Why :func:`ilqr_solve` stopped (the ``status`` it returns with ``return_status=True``)."""

_SMALL_M = 6  # inputs up to this size use the unrolled Cholesky below (no LAPACK call)


# ---- option and shape checks -------------------------------------------------------------
def check_options(tol, atol, reg_init, reg_min, reg_max, reg_factor, alphas, unroll) -> tuple:
    """Validate the static options; return ``alphas`` as a tuple of floats."""

    def concrete(v):
        try:
            return float(v)
        except (TypeError, jax.errors.ConcretizationTypeError):
            return None  # traced: checked by the caller who made it

    for name, v, ok, allowed in (
        ("tol", tol, lambda f: f >= 0, ">= 0"),
        ("atol", atol, lambda f: f >= 0, ">= 0"),
        ("reg_init", reg_init, lambda f: f >= 0, ">= 0"),
        ("reg_min", reg_min, lambda f: f > 0, "> 0"),
        ("reg_max", reg_max, lambda f: f > 0, "> 0"),
        ("reg_factor", reg_factor, lambda f: f > 1, "> 1"),
    ):
        f = concrete(v)
        if f is not None and not (np.isfinite(f) and ok(f)):
            raise ValueError(f"{name}={v!r} is not allowed; it must be finite and {allowed}")
    fmin, fmax = concrete(reg_min), concrete(reg_max)
    if fmin is not None and fmax is not None and fmax < fmin:
        raise ValueError(f"reg_max={reg_max!r} is below reg_min={reg_min!r}; need reg_min <= reg_max")
    try:
        alphas = tuple(float(a) for a in alphas)
    except TypeError:
        raise ValueError(f"alphas={alphas!r} must be a non-empty sequence of step sizes in (0, 1]") from None
    if not alphas or any(not (0.0 < a <= 1.0) for a in alphas):
        raise ValueError(f"alphas={alphas!r} must be a non-empty sequence of step sizes in (0, 1]")
    if not isinstance(unroll, (int, np.integer)) or isinstance(unroll, bool) or unroll < 1:
        raise ValueError(f"unroll={unroll!r} must be an integer >= 1")
    return alphas


def check_max_iters(max_iters) -> None:
    try:
        k = int(max_iters)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return  # traced: the caller's responsibility
    if np.ndim(max_iters) != 0 or k != max_iters or k < 1:
        raise ValueError(f"max_iters={max_iters!r} must be an integer >= 1")


def shape_error(what, expected, got) -> ValueError:
    return ValueError(f"{what} has shape {tuple(got)}, expected {tuple(expected)}")


def as_step(dynamics: Callable, n: int) -> Callable:
    """``dynamics`` with its output reshaped to ``[n]`` (a scalar system may return 0-d)."""

    def step(x, u, t):
        out = jnp.asarray(dynamics(x, u, t))
        if out.size != n:
            raise ValueError(f"dynamics(x, u, t) returned shape {out.shape}, expected ({n},)")
        return jnp.reshape(out, (n,))

    return step


# ---- the pieces --------------------------------------------------------------------------
def rollout(dynamics: Callable, x0, U, *, unroll: int = 1):
    """Open-loop rollout: ``X: [N+1, n]`` with ``x_{t+1} = dynamics(x_t, u_t, t)``.

    ``x0: [n]``, ``U: [N, m]``.
    """
    N = U.shape[0]

    def body(x, inp):
        u, t = inp
        xn = dynamics(x, u, t)
        return xn, xn

    _, Xs = lax.scan(body, x0, (U, jnp.arange(N)), unroll=min(unroll, max(N, 1)))
    return jnp.concatenate([x0[None], Xs], axis=0)


def tracking_cost(C, W, y, S, c, X, U, P=None, z=None):
    """``J = sum_t (C x_t - y_t)^T W_t (C x_t - y_t) + sum_t (u_t - c_t)^T S (u_t - c_t)``
    ``[+ sum_t (x_t - z)^T P_t (x_t - z)]``.

    ``C: [q, n]``, ``W: [N+1, q, q]``, ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``,
    ``X: [N+1, n]``, ``U: [N, m]``, ``P: [N+1, n, n]`` and ``z: [n]`` or None; also works with a
    leading batch axis on ``X`` and ``U``.
    """
    e = X @ C.T - y
    d = U - c
    J = jnp.einsum("...ti,tij,...tj->...", e, W, e) + jnp.einsum("...ti,ij,...tj->...", d, S, d)
    if P is not None:
        f = X - z
        J = J + jnp.einsum("...ti,tij,...tj->...", f, P, f)
    return J


def quadratize(C, W, y, S, c, X, U, P=None, z=None):
    """The exact derivatives of the tracking cost at ``(X, U)``.

    Returns ``Qxx: [N+1, n, n] = 2 C^T W_t C [+ 2 P_t]``, ``qx: [N+1, n] = 2 C^T W_t (C x_t - y_t)
    [+ 2 P_t (x_t - z)]``, ``Ruu: [m, m] = 2 S``, ``ru: [N, m] = 2 S (u_t - c_t)`` (``W``, ``S``,
    ``P`` symmetrised).
    """
    Ws = W + jnp.swapaxes(W, -1, -2)
    Ss = S + S.T
    Qxx = jnp.einsum("ai,tab,bj->tij", C, Ws, C)
    qx = jnp.einsum("ai,tab,tb->ti", C, Ws, X @ C.T - y)
    if P is not None:
        Ps = P + jnp.swapaxes(P, -1, -2)
        Qxx = Qxx + Ps
        qx = qx + jnp.einsum("tij,tj->ti", Ps, X - z)
    ru = (U - c) @ Ss  # Ss symmetric
    return Qxx, qx, Ss, ru


def linearize(dynamics: Callable, X, U):
    """``A: [N, n, n] = df/dx``, ``B: [N, n, m] = df/du`` at ``(x_t, u_t, t)``, t = 0..N-1.

    One forward-mode Jacobian in the stacked ``(x, u)`` (``n + m`` tangents), vmapped over t.
    """
    N, m = U.shape
    n = X.shape[1]

    def f(z, t):
        return dynamics(z[:n], z[n:], t)

    Z = jnp.concatenate([X[:-1], U], axis=1)
    J = jax.vmap(jax.jacfwd(f))(Z, jnp.arange(N))
    return J[:, :, :n], J[:, :, n:]


def _spd_solve(A, B):
    """Solve ``A X = B`` for symmetric ``A: [m, m]``, ``B: [m, p]`` by Cholesky.

    Returns ``(X, ok)`` with ``ok`` false when ``A`` is not positive definite (``X`` is then
    finite garbage). Small ``m`` is unrolled into scalar operations (no LAPACK call).
    """
    m = A.shape[0]
    if m > _SMALL_M:
        L = jnp.linalg.cholesky(A)
        ok = jnp.all(jnp.isfinite(L))
        L = jnp.where(ok, L, jnp.eye(m, dtype=A.dtype))
        return jax.scipy.linalg.cho_solve((L, True), B), ok
    tiny = jnp.finfo(A.dtype).tiny
    L = [[None] * m for _ in range(m)]
    ok = jnp.asarray(True)
    for j in range(m):
        s = A[j, j] - sum((L[j][k] ** 2 for k in range(j)), 0.0)
        ok = ok & (s > 0)
        d = jnp.sqrt(jnp.where(s > tiny, s, 1.0))
        L[j][j] = d
        for i in range(j + 1, m):
            L[i][j] = (A[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), 0.0)) / d
    Yr = [None] * m
    for i in range(m):  # L Y = B
        Yr[i] = (B[i] - sum((L[i][k] * Yr[k] for k in range(i)), 0.0)) / L[i][i]
    Xr = [None] * m
    for i in reversed(range(m)):  # L^T X = Y
        Xr[i] = (Yr[i] - sum((L[k][i] * Xr[k] for k in range(i + 1, m)), 0.0)) / L[i][i]
    return jnp.stack(Xr), ok


def lqr_backward(A, B, Qxx, qx, Ruu, ru, mu, *, unroll: int = 1):
    """Backward pass: time-varying LQR on the local model, with ``Q_uu + mu I``.

    Minimises ``sum_t 1/2 dx^T Qxx_t dx + qx_t^T dx + 1/2 du^T Ruu du + ru_t^T du`` (terminal
    ``1/2 dx^T Qxx_N dx + qx_N^T dx``) subject to ``dx_{t+1} = A_t dx_t + B_t du_t``.

    Args:
      A: ``[N, n, n]``, B: ``[N, n, m]``, Qxx: ``[N+1, n, n]``, qx: ``[N+1, n]``,
      Ruu: ``[m, m]``, ru: ``[N, m]``, mu: scalar regularisation ``>= 0``.

    Returns:
      ``K: [N, m, n]``, ``k: [N, m]`` (the law ``du_t = k_t + K_t dx_t``), ``dV: [2]`` with the
      model's cost change for a step ``alpha`` being ``alpha dV[0] + alpha^2 dV[1]``, and
      ``ok``: false when some ``Q_uu + mu I`` was not positive definite.
    """
    m = Ruu.shape[0]
    eye = jnp.eye(m, dtype=Ruu.dtype)

    def body(carry, inp):
        V, v, dV, ok = carry
        At, Bt, Qt, qt, rt = inp
        Qx = qt + At.T @ v
        Qu = rt + Bt.T @ v
        VA = V @ At
        VB = V @ Bt
        Qxx_ = Qt + At.T @ VA
        Qux = Bt.T @ VA
        Quu = Ruu + Bt.T @ VB
        Quu = 0.5 * (Quu + Quu.T)
        sol, okt = _spd_solve(Quu + mu * eye, jnp.concatenate([Qu[:, None], Qux], axis=1))
        kt, Kt = -sol[:, 0], -sol[:, 1:]
        QuuK = Quu @ Kt
        Vn = Qxx_ + Kt.T @ QuuK + Kt.T @ Qux + Qux.T @ Kt
        Vn = 0.5 * (Vn + Vn.T)
        vn = Qx + Kt.T @ (Quu @ kt) + Kt.T @ Qu + Qux.T @ kt
        dV = dV + jnp.stack([kt @ Qu, 0.5 * kt @ (Quu @ kt)])
        return (Vn, vn, dV, ok & okt), (Kt, kt)

    N = A.shape[0]
    init = (Qxx[-1], qx[-1], jnp.zeros(2, dtype=Qxx.dtype), jnp.asarray(True))
    (_, _, dV, ok), (K, k) = lax.scan(
        body, init, (A, B, Qxx[:-1], qx[:-1], ru), reverse=True, unroll=min(unroll, max(N, 1))
    )
    return K, k, dV, ok


def line_search(dynamics: Callable, cost_fn: Callable, X, U, K, k, alphas, *, unroll: int = 1):
    """Closed-loop forward passes for all step sizes at once; the lowest-cost one.

    ``u_t = ubar_t + alpha k_t + K_t (x_t - xbar_t)``, ``x_{t+1} = dynamics(x_t, u_t, t)``,
    ``x_0 = xbar_0``, for every ``alpha`` in ``alphas: [a]`` (vmapped).

    Args:
      X: ``[N+1, n]``, U: ``[N, m]`` the current trajectory, K: ``[N, m, n]``, k: ``[N, m]``,
      cost_fn: ``(X [a, N+1, n], U [a, N, m]) -> [a]``.

    Returns:
      ``(X_new, U_new, J_new, alpha)`` for the step size of lowest cost (non-finite costs count
      as ``+inf``); whether it is a decrease is the caller's test.
    """
    N = U.shape[0]

    def forward(alpha):
        def body(x, inp):
            xb, ub, Kt, kt, t = inp
            u = ub + alpha * kt + Kt @ (x - xb)
            xn = dynamics(x, u, t)
            return xn, (xn, u)

        _, (Xs, Us) = lax.scan(body, X[0], (X[:-1], U, K, k, jnp.arange(N)), unroll=min(unroll, max(N, 1)))
        return jnp.concatenate([X[0][None], Xs], axis=0), Us

    Xa, Ua = jax.vmap(forward)(alphas)
    Ja = cost_fn(Xa, Ua)
    Ja = jnp.where(jnp.isfinite(Ja), Ja, jnp.inf)
    i = jnp.argmin(Ja)
    return Xa[i], Ua[i], Ja[i], alphas[i]
