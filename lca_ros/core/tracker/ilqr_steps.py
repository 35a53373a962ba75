"""The pieces of iLQR, each pure and traceable: rollouts, the tracking cost and its exact
derivatives, the linearised dynamics, the backward pass (a time-varying LQR step) and the
line search; with the option and shape checks the solver shares. Notation: :mod:`.ilqr`.

Written for XLA on CPU, where the sequential scans (the backward pass, the forward passes) cost
what their steps' operations cost to launch, not their arithmetic: small matrix products are
broadcast multiplies and sums (:func:`mm`, :func:`mv`), which fuse, not dots (library calls);
each step of a scan carries and writes as few arrays as possible (:func:`riccati` carries one
matrix, the forward pass writes ``(x, u)`` as one array). docs/speed.md has the profile.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ... import _jax  # noqa: F401  (float64 + the compile cache, before any tracing)

__all__ = ["DEFAULTS", "as_step", "augmented_model", "check_max_iters", "check_options", "cost_gradients",
           "cost_hessians", "jacobian", "line_search", "linearize", "lqr_backward", "mm", "mv", "quadratize",
           "riccati", "rollout", "shape_error", "tracking_cost"]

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

_ADJUGATE_M = 4  # inputs up to this size are solved by the adjugate (one division, one fused loop)
_SMALL_M = 6  # inputs up to this size use an unrolled Cholesky (no LAPACK call)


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


# ---- small matrix products, written to fuse ----------------------------------------------
def mm(a, b):
    """``a @ b`` for small matrices ``a: [..., i, j]``, ``b: [..., j, k]`` (batch axes broadcast).

    The sum over ``j`` is written out, ``sum_j a[..., :, j] b[..., j, :]`` in the order of ``j``:
    elementwise operations the size of the result, which XLA fuses with their neighbours. A dot
    on CPU is a library call (about 1 us each, what a whole fused step of the scans below costs),
    and a broadcast product reduced over ``j`` is an array ``j`` times larger, which from 4096
    elements on XLA hands to a library too (YNNPACK).
    """
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j, None] * b[..., None, j, :]
    return out


def mv(a, x):
    """``a @ x`` for ``a: [..., i, j]``, ``x: [..., j]`` (batch axes broadcast), as :func:`mm`."""
    out = a[..., :, 0] * x[..., None, 0]
    for j in range(1, a.shape[-1]):
        out = out + a[..., :, j] * x[..., None, j]
    return out


def _mt_reduced(a, bT):
    """``a @ bT^T`` for small matrices ``a: [i, j]``, ``bT: [k, j]``, as a broadcast product
    reduced over its last axis. A reduction ends a fused loop, so its result is computed once and
    kept, where the written-out sum of :func:`mm` is fused into each consumer and recomputed for
    every element that reads it (the chained products of a Riccati step, whose results every
    element of the next product reads); reduced over the last axis it reads rows, which is
    faster than a middle axis."""
    return jnp.sum(a[..., :, None, :] * bT[..., None, :, :], axis=-1)


def _quadratic_form(e, W):
    """``sum_t e_t^T W_t e_t`` over the last two axes of ``e: [..., T, k]``, ``W: [T, k, k]`` or ``[k, k]``."""
    return jnp.sum(e * mv(W, e), axis=(-2, -1))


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
    leading batch axis on ``X`` and ``U`` (then ``J`` has that axis).
    """
    J = _quadratic_form(mv(C, X) - y, W) + _quadratic_form(U - c, S)
    if P is not None:
        J = J + _quadratic_form(X - z, P)
    return J


def cost_hessians(C, W, S, P=None):
    """The tracking cost's Hessians, which do not depend on ``(X, U)``: ``Qxx: [N+1, n, n] =
    C^T (W_t + W_t^T) C [+ P_t + P_t^T]`` and ``Ruu: [m, m] = S + S^T``."""
    Ws = W + jnp.swapaxes(W, -1, -2)
    Qxx = mm(jnp.swapaxes(C, 0, 1), mm(Ws, C))
    if P is not None:
        Qxx = Qxx + P + jnp.swapaxes(P, -1, -2)
    return Qxx, S + S.T


def cost_gradients(C, W, y, S, c, X, U, P=None, z=None):
    """The tracking cost's gradients at ``(X, U)``: ``qx: [N+1, n] = C^T (W_t + W_t^T) (C x_t -
    y_t) [+ (P_t + P_t^T)(x_t - z)]``, ``ru: [N, m] = (S + S^T)(u_t - c_t)``."""
    Ws = W + jnp.swapaxes(W, -1, -2)
    qx = mv(mm(jnp.swapaxes(C, 0, 1), Ws), mv(C, X) - y)
    if P is not None:
        qx = qx + mv(P + jnp.swapaxes(P, -1, -2), X - z)
    return qx, mv(S + S.T, U - c)


def quadratize(C, W, y, S, c, X, U, P=None, z=None):
    """The exact derivatives of the tracking cost at ``(X, U)``: ``(Qxx, qx, Ruu, ru)`` of
    :func:`cost_hessians` and :func:`cost_gradients` (``W``, ``S``, ``P`` symmetrised)."""
    Qxx, Ruu = cost_hessians(C, W, S, P)
    qx, ru = cost_gradients(C, W, y, S, c, X, U, P, z)
    return Qxx, qx, Ruu, ru


def jacobian(dynamics: Callable, X, U):
    """``J: [N, n, m + n] = (df/du, df/dx)`` at ``(x_t, u_t, t)``, t = 0..N-1.

    One forward-mode Jacobian in the stacked ``(u, x)`` (``m + n`` tangents), vmapped over t.
    """
    N, m = U.shape

    def f(w, t):
        return dynamics(w[m:], w[:m], t)

    return jax.vmap(jax.jacfwd(f))(jnp.concatenate([U, X[:-1]], axis=1), jnp.arange(N))


def linearize(dynamics: Callable, X, U):
    """``A: [N, n, n] = df/dx``, ``B: [N, n, m] = df/du`` at ``(x_t, u_t, t)``, t = 0..N-1
    (:func:`jacobian` split)."""
    m = U.shape[1]
    J = jacobian(dynamics, X, U)
    return J[:, :, m:], J[:, :, :m]


def _det(A, rows, cols):
    """``det A[rows][:, cols]`` by Laplace expansion along the first row (a few inputs only)."""
    if len(rows) == 1:
        return A[rows[0], cols[0]]
    out = 0.0
    for k, c in enumerate(cols):
        term = A[rows[0], c] * _det(A, rows[1:], cols[:k] + cols[k + 1:])
        out = out + term if k % 2 == 0 else out - term
    return out


def _spd_solve(A, B):
    """Solve ``A X = B`` for symmetric ``A: [m, m]``, ``B: [m, p]``.

    Returns ``(X, ok)`` with ``ok`` false when ``A`` is not positive definite (``X`` is then
    finite garbage or inf). Up to :data:`_ADJUGATE_M` inputs ``X = adj(A) B / det A`` (cofactors
    written out: one division, so XLA fuses the whole solve into one loop) and ``ok`` is
    Sylvester's test (every leading principal minor positive); up to :data:`_SMALL_M` an unrolled
    Cholesky; above, LAPACK's.
    """
    m = A.shape[0]
    idx = list(range(m))
    if m <= _ADJUGATE_M:
        adj = [[1.0]] if m == 1 else [[(1 - 2 * ((i + j) % 2)) * _det(A, idx[:j] + idx[j + 1:], idx[:i] + idx[i + 1:])
                                       for j in range(m)] for i in range(m)]
        ok = A[0, 0] > 0
        for k in range(2, m + 1):
            ok = ok & (_det(A, idx[:k], idx[:k]) > 0)
        det = jnp.where(ok, sum(A[0, j] * adj[j][0] for j in range(m)), 1.0)
        return jnp.stack([sum(adj[i][j] * B[j] for j in range(m)) for i in range(m)]) / det, ok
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


def augmented_model(J, Qxx, qx, Ruu, ru):
    """The local model in the variable ``z_t = (du_t, dx_t, 1)`` of size ``a = m + n + 1``.

    The model ``dx_{t+1} = B_t du_t + A_t dx_t`` is ``xb_{t+1} = Fb_t z_t`` with ``xb = (dx, 1)``,
    ``Fb_t = [[B_t, A_t, 0], [0, 0, 1]]: [n+1, a]``; the stage cost ``1/2 z^T Qb_t z`` with
    ``Qb_t = [[Ruu, 0, ru_t], [0, Qxx_t, qx_t], [ru_t^T, qx_t^T, 0]]: [a, a]``; the terminal cost
    ``1/2 xb^T Vb_N xb``, ``Vb_N = [[Qxx_N, qx_N], [qx_N^T, 0]]: [n+1, n+1]``.

    Args:
      J: ``[N, n, m+n]`` (:func:`jacobian`), Qxx: ``[N+1, n, n]``, qx: ``[N+1, n]``,
      Ruu: ``[m, m]``, ru: ``[N, m]``.

    Returns:
      ``(Fb [N, n+1, a], Qb [N, a, a], Vb_N [n+1, n+1])``.
    """
    N, n, m = J.shape[0], J.shape[1], ru.shape[1]
    dt = Qxx.dtype
    zeros = jnp.zeros
    Fb = jnp.concatenate([jnp.concatenate([J, zeros((N, n, 1), dt)], axis=2),
                          jnp.broadcast_to(jnp.eye(1, m + n + 1, m + n, dtype=dt), (N, 1, m + n + 1))], axis=1)
    r, q = ru[:, :, None], qx[:-1, :, None]
    Qb = jnp.concatenate([
        jnp.concatenate([jnp.broadcast_to(Ruu, (N, m, m)), zeros((N, m, n), dt), r], axis=2),
        jnp.concatenate([zeros((N, n, m), dt), Qxx[:-1], q], axis=2),
        jnp.concatenate([jnp.swapaxes(r, 1, 2), jnp.swapaxes(q, 1, 2), zeros((N, 1, 1), dt)], axis=2),
    ], axis=1)
    VbN = jnp.concatenate([jnp.concatenate([Qxx[-1], qx[-1][:, None]], axis=1),
                           jnp.concatenate([qx[-1], zeros((1,), dt)])[None]], axis=0)
    return Fb, Qb, VbN


def riccati(Fb, Qb, VbN, mu, m: int, *, unroll: int = 1):
    """The backward pass on the augmented model (:func:`augmented_model`), ``Q_uu + mu I``.

    With ``Vb_{t+1}`` the cost-to-go, ``H_t = Qb_t + Fb_t^T Vb_{t+1} Fb_t: [a, a]`` is the stage's
    Q-function; in its blocks ``H_uu: [m, m]`` and ``H_ux = (Q_ux | Q_u): [m, n+1]``::

        L_t     = -(H_uu + mu I)^{-1} H_ux = (K_t | k_t)          (the law du = K dx + k)
        Vb_t    = H_xx + H_xu L_t + L_t^T H_ux + L_t^T H_uu L_t   (symmetrised)

    The corner of ``Vb_t`` sums ``2 k^T Q_u + k^T Q_uu k`` over the steps from ``t``: twice the
    model's cost change of the full step. The step carries the single matrix ``Vb`` and writes the
    single array ``(K | k | ok)``; its products are reductions over rows, the solve is one fused
    loop (:func:`_spd_solve`), so XLA runs it as a few fused loops with no library call (a step
    of at most 8 operations runs on one thread: beyond, XLA's executor hands them between threads).

    Returns:
      ``L: [N, m, n+1] = (K | k)``, ``dV``: the model's cost change of a full step, and ``ok``:
      false when some ``Q_uu + mu I`` was not positive definite.
    """
    N, nb = Fb.shape[0], Fb.shape[1]
    eye = jnp.eye(m, dtype=Qb.dtype)

    def body(Vb, inp):
        Qt, FTt = inp
        H = Qt + _mt_reduced(FTt, _mt_reduced(FTt, Vb))  # Fb^T (Vb Fb), Vb symmetric
        Hux = H[:m, m:]
        Huu = 0.5 * (H[:m, :m] + H[:m, :m].T)
        sol, okt = _spd_solve(Huu + mu * eye, Hux)
        L = -sol
        out = jnp.concatenate([L, jnp.broadcast_to(okt.astype(Qb.dtype), (m, 1))], axis=1)
        return _cost_to_go(H, Huu, L, m), out

    VbN = 0.5 * (VbN + VbN.T)
    Vb0, out = lax.scan(body, VbN, (Qb, jnp.swapaxes(Fb, 1, 2)), reverse=True, unroll=min(unroll, max(N, 1)))
    return out[:, :, :nb], 0.5 * Vb0[-1, -1], jnp.all(out[:, :, nb] > 0)


def _cost_to_go(H, Huu, L, m):
    """``Vb = H_xx + H_xu L + L^T (H_ux + H_uu L)``, symmetrised, for ``H: [a, a]``, ``L: [m, n+1]``,
    the sums over the ``m`` inputs written out (one fused loop)."""
    T = [H[k, m:] + sum(Huu[k, j] * L[j] for j in range(m)) for k in range(m)]  # rows of H_ux + H_uu L
    V = H[m:, m:] + sum(H[m:, k, None] * L[k][None, :] + L[k][:, None] * T[k][None, :] for k in range(m))
    return 0.5 * (V + V.T)


def lqr_backward(A, B, Qxx, qx, Ruu, ru, mu, *, unroll: int = 1):
    """Backward pass: time-varying LQR on the local model, with ``Q_uu + mu I``.

    Minimises ``sum_t 1/2 dx^T Qxx_t dx + qx_t^T dx + 1/2 du^T Ruu du + ru_t^T du`` (terminal
    ``1/2 dx^T Qxx_N dx + qx_N^T dx``) subject to ``dx_{t+1} = A_t dx_t + B_t du_t``
    (:func:`riccati` on :func:`augmented_model`).

    Args:
      A: ``[N, n, n]``, B: ``[N, n, m]``, Qxx: ``[N+1, n, n]``, qx: ``[N+1, n]``,
      Ruu: ``[m, m]``, ru: ``[N, m]``, mu: scalar regularisation ``>= 0``.

    Returns:
      ``K: [N, m, n]``, ``k: [N, m]`` (the law ``du_t = k_t + K_t dx_t``), ``dV``: the model's
      cost change of the full step (``sum_t k_t^T Q_u + 1/2 k_t^T Q_uu k_t``), and ``ok``: false
      when some ``Q_uu + mu I`` was not positive definite.
    """
    n, m = B.shape[1], B.shape[2]
    L, dV, ok = riccati(*augmented_model(jnp.concatenate([B, A], axis=2), Qxx, qx, Ruu, ru), mu, m, unroll=unroll)
    return L[:, :, :n], L[:, :, n], dV, ok


def line_search(dynamics: Callable, cost_fn: Callable, X, U, K, k, alphas, *, unroll: int = 1):
    """Closed-loop forward passes for all step sizes at once; the lowest-cost one.

    ``u_t = ubar_t + alpha k_t + K_t (x_t - xbar_t)``, ``x_{t+1} = dynamics(x_t, u_t, t)``,
    ``x_0 = xbar_0``, for every ``alpha`` in ``alphas: [a]`` (one scan over t of the ``[a, n]``
    states; each step writes the one array ``(x_{t+1}, u_t)``).

    Args:
      X: ``[N+1, n]``, U: ``[N, m]`` the current trajectory, K: ``[N, m, n]``, k: ``[N, m]``,
      cost_fn: ``(X [a, N+1, n], U [a, N, m]) -> [a]``.

    Returns:
      ``(X_new, U_new, J_new, alpha)`` for the step size of lowest cost (non-finite costs count
      as ``+inf``); whether it is a decrease is the caller's test.
    """
    N, n = X.shape[0] - 1, X.shape[1]
    na = alphas.shape[0]
    al = alphas[:, None]
    step = jax.vmap(dynamics, in_axes=(0, 0, None))

    def body(x, inp):
        xb, ub, Kt, kt, t = inp
        u = ub + al * kt + mv(Kt, x - xb)
        xn = step(x, u, t)
        return xn, jnp.concatenate([xn, u], axis=1)

    x0 = jnp.broadcast_to(X[0], (na, n))
    _, out = lax.scan(body, x0, (X[:-1], U, K, k, jnp.arange(N)), unroll=min(unroll, max(N, 1)))
    out = jnp.swapaxes(out, 0, 1)
    Xa = jnp.concatenate([x0[:, None], out[:, :, :n]], axis=1)
    Ua = out[:, :, n:]
    Ja = cost_fn(Xa, Ua)
    Ja = jnp.where(jnp.isfinite(Ja), Ja, jnp.inf)
    i = jnp.argmin(Ja)
    return Xa[i], Ua[i], Ja[i], alphas[i]
