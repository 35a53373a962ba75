"""iLQR for the tracking form: the nonlinear (x, u)-update of ADMM, paper eq. (6b), and the
standalone iLQR baseline on the original objective (eq. 1).

Notation (that of :mod:`lca_ros.core.problem`):

- ``x_t`` state ``[n]``, ``u_t`` input ``[m]``, ``t = 0..N`` the step; ``X: [N+1, n]``,
  ``U: [N, m]``.
- ``dynamics(x, u, t) -> x_next``: one step of the discrete dynamics, JAX-traceable, ``t`` an
  integer step index; ``x_0 = x0`` is given.
- ``C: [q, n]`` the reference map ``r = C x``.
- the cost is the tracking form of :class:`~lca_ros.core.tracker.cost.TrackingCost`,
  ``W: [N+1, q, q]``, ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``::

      J(X, U) = sum_{t=0..N} (C x_t - y_t)^T W_t (C x_t - y_t)
              + sum_{t=0..N-1} (u_t - c_t)^T S (u_t - c_t)

  minimised subject to ``x_{t+1} = dynamics(x_t, u_t, t)``, ``x_0 = x0``.

The cost is exactly quadratic in ``(C x, u)``, so its Hessians are used as they are
(``2 C^T W_t C``, ``2 S``); only the dynamics are linearised, to first order (Gauss-Newton):
``A_t = df/dx``, ``B_t = df/du`` at the current trajectory, by ``jax.jacfwd`` vmapped over t.
Each iteration is one backward pass (a time-varying LQR on that model, with a
Levenberg-Marquardt term ``mu I`` added to ``Q_uu``) and one line search, a vectorised one:
the closed-loop forward pass ``u_t = ubar_t + alpha k_t + K_t (x_t - xbar_t)`` runs for a fixed
set of step sizes at once (``vmap``) and the one with the lowest cost is taken, if it lowers
the cost at all.

Pieces, each pure and traceable: :func:`rollout`, :func:`tracking_cost`, :func:`quadratize`,
:func:`linearize`, :func:`lqr_backward`, :func:`line_search`; the solver :func:`ilqr_solve`
composes them in a ``lax.while_loop`` and can itself be called inside an outer ``jax.jit`` /
``lax.while_loop`` (the fused ADMM loop). :class:`ILQR` holds one ``jax.jit`` of it per
(dynamics, C, n, m, N); :class:`ILQRTracker` is the ADMM feedback layer and
:func:`solve_ilqr_baseline` the paper's baseline. Scalar systems (``n = m = 1``) work, also
when ``dynamics`` returns a 0-d array.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ..problem import Problem
from .cost import ILQRGains, TrackingCost, TrackResult, admm_tracking_cost, objective_cost

__all__ = [
    "DEFAULTS",
    "STATUS",
    "rollout",
    "tracking_cost",
    "quadratize",
    "linearize",
    "lqr_backward",
    "line_search",
    "ilqr_solve",
    "ILQRResult",
    "ILQR",
    "get_ilqr",
    "ILQRTracker",
    "solve_ilqr_baseline",
    "solve_ilqr_baseline_batch",
]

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
def _check_options(tol, atol, reg_init, reg_min, reg_max, reg_factor, alphas, unroll) -> tuple:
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


def _check_max_iters(max_iters) -> None:
    try:
        k = int(max_iters)
    except (TypeError, jax.errors.ConcretizationTypeError):
        return  # traced: the caller's responsibility
    if np.ndim(max_iters) != 0 or k != max_iters or k < 1:
        raise ValueError(f"max_iters={max_iters!r} must be an integer >= 1")


def _shape_error(what, expected, got) -> ValueError:
    return ValueError(f"{what} has shape {tuple(got)}, expected {tuple(expected)}")


def _as_step(dynamics: Callable, n: int) -> Callable:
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


def tracking_cost(C, W, y, S, c, X, U):
    """``J = sum_t (C x_t - y_t)^T W_t (C x_t - y_t) + sum_t (u_t - c_t)^T S (u_t - c_t)``.

    ``C: [q, n]``, ``W: [N+1, q, q]``, ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``,
    ``X: [N+1, n]``, ``U: [N, m]``; also works with a leading batch axis on ``X`` and ``U``.
    """
    e = X @ C.T - y
    d = U - c
    return jnp.einsum("...ti,tij,...tj->...", e, W, e) + jnp.einsum("...ti,ij,...tj->...", d, S, d)


def quadratize(C, W, y, S, c, X, U):
    """The exact derivatives of the tracking cost at ``(X, U)``.

    Returns ``Qxx: [N+1, n, n] = 2 C^T W_t C``, ``qx: [N+1, n] = 2 C^T W_t (C x_t - y_t)``,
    ``Ruu: [m, m] = 2 S``, ``ru: [N, m] = 2 S (u_t - c_t)`` (``W``, ``S`` symmetrised).
    """
    Ws = W + jnp.swapaxes(W, -1, -2)
    Ss = S + S.T
    Qxx = jnp.einsum("ai,tab,bj->tij", C, Ws, C)
    qx = jnp.einsum("ai,tab,tb->ti", C, Ws, X @ C.T - y)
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


# ---- the solver --------------------------------------------------------------------------
def _open_loop(f, cost_fn, x0, U, unroll):
    X = rollout(f, x0, U, unroll=unroll)
    return X, U, cost_fn(X, U)


def ilqr_solve(
    dynamics: Callable,
    C,
    x0,
    U0,
    W,
    y,
    S,
    c,
    max_iters,
    *,
    tol=DEFAULTS["tol"],
    atol=DEFAULTS["atol"],
    reg_init=DEFAULTS["reg_init"],
    reg_min=DEFAULTS["reg_min"],
    reg_max=DEFAULTS["reg_max"],
    reg_factor=DEFAULTS["reg_factor"],
    alphas: Sequence[float] = DEFAULTS["alphas"],
    unroll: int = DEFAULTS["unroll"],
    return_status: bool = False,
):
    """Minimise the tracking cost (module docstring) by iLQR; pure and traceable.

    ``dynamics``, ``C`` (a concrete ``[q, n]`` array), ``alphas``, ``unroll`` and
    ``return_status`` are static; ``x0: [n]``, ``U0: [N, m]`` (initial guess), ``W: [N+1, q, q]``,
    ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``, ``max_iters`` and the float options may be
    traced, so changing any of them does not retrace an enclosing ``jit``. ``S`` should be
    positive definite (it is for every cost of :mod:`.cost`); ``W`` positive semidefinite.

    Termination, checked after every iteration (one backward pass + one line search):

    1. converged: the accepted step lowered the cost by at most ``tol |J| + atol``, or the
       decrease the local model predicts for a full step from the new trajectory is at most
       that (a stationary point: the gradient in ``U`` vanishes);
    2. ``max_iters`` iterations executed;
    3. no step size lowers the cost although ``mu`` is already ``reg_max``.

    A failed iteration (no step size lowers the cost, or ``Q_uu + mu I`` not positive definite)
    keeps the trajectory and multiplies ``mu`` by ``reg_factor`` (from 0 it jumps to
    ``reg_min``); an accepted one divides it (below ``reg_min`` it drops to 0).

    Returns:
      ``(X [N+1, n], U [N, m], K [N, m, n], iterations, cost)``, plus ``status`` (a key of
      :data:`STATUS`) when ``return_status``; ``iterations`` (int32) and ``cost`` are scalars.
      ``X`` is the rollout of ``U`` (bit for bit: the accepted forward pass). ``K`` are the
      gains of the linearisation at the returned ``(X, U)``, so that
      ``u_t = U_t + K_t (x_t - X_t)`` is the local feedback law. ``iterations`` is the paper's
      oracle count: an iteration is a line search followed by the backward pass at the
      trajectory it leaves (which gives the next step, the test of rule 1 and the final ``K``);
      the set-up backward pass at ``rollout(U0)`` is not counted, so ``iterations`` is 0 when
      ``U0`` already passes rule 1.

    Raises:
      ValueError: on a bad option value or inconsistent shapes (checked at trace time).
    """
    alphas = _check_options(tol, atol, reg_init, reg_min, reg_max, reg_factor, alphas, unroll)
    _check_max_iters(max_iters)
    C = np.asarray(C, dtype=float)
    if C.ndim != 2:
        raise _shape_error("C", ("q", "n"), C.shape)
    q, n = C.shape
    ftype = jnp.result_type(float)
    x0 = jnp.asarray(x0, dtype=ftype)
    U0 = jnp.asarray(U0, dtype=ftype)
    W, y, S, c = (jnp.asarray(a, dtype=ftype) for a in (W, y, S, c))
    if x0.shape != (n,):
        raise _shape_error("x0", (n,), x0.shape)
    if U0.ndim != 2 or U0.shape[0] < 1:
        raise _shape_error("U0", ("N", "m"), U0.shape)
    N, m = U0.shape
    for what, arr, shape in (("W", W, (N + 1, q, q)), ("y", y, (N + 1, q)), ("S", S, (m, m)), ("c", c, (N, m))):
        if arr.shape != shape:
            raise _shape_error(what, shape, arr.shape)

    f = _as_step(dynamics, n)
    Cj = jnp.asarray(C)
    al = jnp.asarray(alphas, dtype=ftype)
    tol, atol = jnp.asarray(tol, ftype), jnp.asarray(atol, ftype)
    reg_min, reg_max, reg_factor = (jnp.asarray(v, ftype) for v in (reg_min, reg_max, reg_factor))

    def cost_fn(X, U):
        return tracking_cost(Cj, W, y, S, c, X, U)

    def backward(X, U, mu):
        A, B = linearize(f, X, U)
        Qxx, qx, Ruu, ru = quadratize(Cj, W, y, S, c, X, U)
        K, k, dV, ok = lqr_backward(A, B, Qxx, qx, Ruu, ru, mu, unroll=unroll)
        return K, k, -(dV[0] + dV[1]), ok  # predicted decrease of a full step

    def small(dec, J):
        return dec <= tol * jnp.abs(J) + atol

    # Iteration i = -1 is set-up, run by the loop body so that the backward pass is compiled
    # once (compile time): its line search with K = 0, k = 0 is the open-loop rollout of U0
    # (always accepted), its backward pass the one at (rollout(U0), U0).
    N_ = U0.shape[0]
    X = jnp.broadcast_to(x0, (N_ + 1, n))
    K, k = jnp.zeros((N_, m, n), ftype), jnp.zeros((N_, m), ftype)
    init = (jnp.asarray(-1, jnp.int32), X, U0, jnp.asarray(jnp.inf, ftype), K, k, jnp.asarray(True),
            jnp.asarray(reg_init, ftype), jnp.asarray(-1, jnp.int32))

    def cond(s):
        return (s[-1] < 0) & (s[0] < max_iters)

    def body(s):
        i, X, U, J, K, k, ok, mu, _ = s
        setup = i < 0
        # set-up: the open-loop rollout of U0 (what the line search gives for K = 0, k = 0),
        # without the line search's other step sizes
        Xn, Un, Jn = lax.cond(
            setup,
            lambda: _open_loop(f, cost_fn, x0, U, unroll),
            lambda: line_search(f, cost_fn, X, U, K, k, al, unroll=unroll)[:3],
        )
        acc = setup | (ok & (Jn < J))
        conv_step = acc & ~setup & small(J - Jn, J)
        X = jnp.where(acc, Xn, X)
        U = jnp.where(acc, Un, U)
        J = jnp.where(acc, Jn, J)
        failed = ~acc & (mu >= reg_max)
        mu_dn = jnp.where(mu / reg_factor < reg_min, 0.0, mu / reg_factor)
        mu_up = jnp.minimum(jnp.maximum(mu * reg_factor, reg_min), reg_max)
        mu = jnp.where(setup, mu, jnp.where(acc, mu_dn, mu_up))
        K, k, pred, ok = backward(X, U, mu)
        conv = conv_step | (acc & ok & small(pred, J))
        status = jnp.where(conv, 0, jnp.where(failed, 2, -1)).astype(jnp.int32)
        return (i + 1, X, U, J, K, k, ok, mu, status)

    i, X, U, J, K, k, ok, mu, status = lax.while_loop(cond, body, init)
    status = jnp.where(status < 0, 1, status).astype(jnp.int32)
    if return_status:
        return X, U, K, i, J, status
    return X, U, K, i, J


# ---- the compiled solver -----------------------------------------------------------------
@dataclass(frozen=True)
class ILQRResult:
    """``x: [N+1, n]``, ``u: [N, m]``, ``K: [N, m, n]`` (``u_t = u*_t + K_t (x_t - x*_t)``),
    ``iterations`` (backward pass + line search pairs), ``cost`` (the tracking cost of
    ``(x, u)``), ``converged`` (stopped by rule 1 of :func:`ilqr_solve`), and ``status``, why
    it stopped (a value of :data:`STATUS`)."""

    x: np.ndarray
    u: np.ndarray
    K: np.ndarray
    iterations: int
    cost: float
    converged: bool
    status: str = "converged"


class ILQR:
    """One compiled iLQR for fixed ``(dynamics, C, n, m, N)`` and options.

    The ``jax.jit`` is built once; ``x0``, the cost arrays and ``max_iters`` are traced
    arguments, so :meth:`solve` with new values of them reuses the compile. Options as in
    :data:`DEFAULTS` / :func:`ilqr_solve`.
    """

    def __init__(self, dynamics: Callable, C, n: int, m: int, N: int, **options):
        unknown = set(options) - set(DEFAULTS)
        if unknown:
            raise ValueError(f"unknown iLQR option(s) {sorted(unknown)}; allowed: {sorted(DEFAULTS)}")
        for what, v in (("n", n), ("m", m), ("N", N)):
            if not isinstance(v, (int, np.integer)) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{what}={v!r} must be an integer >= 1")
        C = np.array(C, dtype=float)
        if C.ndim != 2 or C.shape[1] != n:
            raise _shape_error("C", ("q", n), C.shape)
        opts = {**DEFAULTS, **options}
        opts["alphas"] = _check_options(**{k: opts[k] for k in DEFAULTS})
        self.dynamics, self.C, self.n, self.m, self.N, self.q = dynamics, C, int(n), int(m), int(N), C.shape[0]
        self.options = opts
        self.traces = 0  # how many times the solver was traced (compiled)

        def solve_fn(x0, U0, W, y, S, c, max_iters):
            self.traces += 1
            return ilqr_solve(dynamics, C, x0, U0, W, y, S, c, max_iters, return_status=True, **opts)

        self._solve = jax.jit(solve_fn)
        # many initial states in one call (the cost and the initial guess shared); each start
        # stops on its own: vmap of a while_loop keeps a stopped start's carry unchanged
        self._solve_batch = jax.jit(jax.vmap(solve_fn, in_axes=(0,) + (None,) * 6))

    def _inputs(self, x0, cost: TrackingCost, u_init):
        n, m, N, q = self.n, self.m, self.N, self.q
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (n,) and not (n == 1 and x0.shape == ()):
            raise _shape_error("x0", (n,), x0.shape)
        if u_init is None:
            U0 = np.zeros((N, m))
        else:
            U0 = np.asarray(u_init, dtype=float)
            if m == 1 and U0.shape == (N,):
                U0 = U0[:, None]
            if U0.shape != (N, m):
                raise _shape_error("u_init", (N, m), U0.shape)
        W, y, S, c = (np.asarray(a, dtype=float) for a in (cost.W, cost.y, cost.S, cost.c))
        if q == 1 and y.shape == (N + 1,):
            y = y[:, None]
        if m == 1 and c.shape == (N,):
            c = c[:, None]
        for what, arr, shape in (("W", W, (N + 1, q, q)), ("y", y, (N + 1, q)), ("S", S, (m, m)), ("c", c, (N, m))):
            if arr.shape != shape:
                raise _shape_error(f"cost.{what}", shape, arr.shape)
        return x0.reshape(n), U0, W, y, S, c

    def solve(self, x0, cost: TrackingCost, u_init=None, max_iters: int = 200) -> ILQRResult:
        """Solve from ``x0: [n]`` with initial guess ``u_init: [N, m]`` (default zeros)."""
        _check_max_iters(max_iters)
        args = self._inputs(x0, cost, u_init)
        X, U, K, it, J, st = self._solve(*args, np.int32(max_iters))
        status = STATUS[int(st)]
        return ILQRResult(
            x=np.asarray(X), u=np.asarray(U), K=np.asarray(K), iterations=int(it), cost=float(J),
            converged=status == "converged", status=status,
        )


    def solve_batch(self, x0s, cost: TrackingCost, u_init=None, max_iters: int = 200) -> list[ILQRResult]:
        """:meth:`solve` from each of ``x0s: [B, n]`` in one compiled call (one compile per ``B``);
        one :class:`ILQRResult` per start, equal to its single solve's."""
        _check_max_iters(max_iters)
        x0s = np.asarray(x0s, dtype=float)
        if x0s.ndim != 2 or x0s.shape[1] != self.n or x0s.shape[0] < 1:
            raise _shape_error("x0s", ("B", self.n), x0s.shape)
        _, *args = self._inputs(x0s[0], cost, u_init)
        out = jax.device_get(self._solve_batch(x0s, *args, np.int32(max_iters)))
        results = []
        for X, U, K, it, J, st in zip(*out):
            status = STATUS[int(st)]
            results.append(ILQRResult(x=np.asarray(X), u=np.asarray(U), K=np.asarray(K), iterations=int(it),
                                      cost=float(J), converged=status == "converged", status=status))
        return results


_ILQR_CACHE: dict = {}


def _options_key(options: dict) -> tuple:
    opts = {**DEFAULTS, **options}
    opts["alphas"] = tuple(float(a) for a in opts["alphas"])
    return tuple(sorted(opts.items()))


def get_ilqr(dynamics: Callable, C, n: int, m: int, N: int, **options) -> ILQR:
    """The shared :class:`ILQR` for ``(dynamics, C, n, m, N, options)`` (built on first use).

    ADMM's tracker and the baseline on the same scenario hold the same instance, so the
    solver compiles once per process (and the persistent cache serves later processes).
    """
    Ca = np.asarray(C, dtype=float)
    key = (dynamics, Ca.shape, Ca.tobytes(), int(n), int(m), int(N), _options_key(options))
    inst = _ILQR_CACHE.get(key)
    if inst is None:
        inst = _ILQR_CACHE[key] = ILQR(dynamics, Ca, n, m, N, **options)
    return inst


def _u_guess(problem: Problem, u_init) -> np.ndarray:
    if u_init is None:
        return np.tile(np.asarray(problem.u_ref, dtype=float), (problem.N, 1))
    return np.asarray(u_init, dtype=float)


# ---- the ADMM feedback layer and the baseline ----------------------------------------------
class ILQRTracker:
    """The (x, u)-update of ADMM, eq. (6b), by a few warm-started iLQR iterations.

    ``track`` minimises :func:`~lca_ros.core.tracker.cost.admm_tracking_cost` from ``x0``,
    starting from ``u_init`` (the previous ADMM iterate's ``u``; default ``u_ref`` tiled), with
    at most ``max_iters`` iterations. Returns a :class:`TrackResult` with ``ILQRGains(K)``.
    """

    def __init__(self, problem: Problem, max_iters: int = 10, **options):
        _check_max_iters(max_iters)
        self.problem = problem
        self.max_iters = int(max_iters)
        self.solver = get_ilqr(problem.dynamics, problem.C, problem.n, problem.m, problem.N, **options)
        self.last: ILQRResult | None = None

    def track(self, x0, r, v, rho, a=None, w=None, u_init=None) -> TrackResult:
        if (a is None) != (w is None):
            raise ValueError("a and w go together: pass both (input reference on) or neither")
        if not float(rho) > 0:
            raise ValueError(f"rho={rho!r} must be > 0")
        cost = admm_tracking_cost(self.problem, r, v, rho, a, w)
        res = self.solver.solve(x0, cost, _u_guess(self.problem, u_init), self.max_iters)
        self.last = res
        return TrackResult(x=res.x, u=res.u, gains=ILQRGains(res.K), iterations=res.iterations)


def solve_ilqr_baseline(problem: Problem, max_iters: int = 200, u_init=None, **options) -> ILQRResult:
    """The paper's standalone iLQR on the original objective (eq. 1), from ``problem.x0``.

    ``u_init`` defaults to ``u_ref`` tiled; ``cost`` in the result is the objective of eq. (1).
    """
    solver = get_ilqr(problem.dynamics, problem.C, problem.n, problem.m, problem.N, **options)
    return solver.solve(problem.x0, objective_cost(problem), _u_guess(problem, u_init), max_iters)


def solve_ilqr_baseline_batch(problem: Problem, x0s, max_iters: int = 200, u_init=None,
                              **options) -> list[ILQRResult]:
    """:func:`solve_ilqr_baseline` from each of ``x0s: [B, n]`` in one compiled call."""
    solver = get_ilqr(problem.dynamics, problem.C, problem.n, problem.m, problem.N, **options)
    return solver.solve_batch(x0s, objective_cost(problem), _u_guess(problem, u_init), max_iters)
