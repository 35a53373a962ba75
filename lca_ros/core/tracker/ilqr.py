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

Pieces, each pure and traceable (:mod:`.ilqr_steps`): :func:`rollout`, :func:`tracking_cost`,
:func:`quadratize`, :func:`linearize`, :func:`lqr_backward`, :func:`line_search`; the solver :func:`ilqr_solve`
composes them in a ``lax.while_loop`` and can itself be called inside an outer ``jax.jit`` /
``lax.while_loop`` (the fused ADMM loop). :class:`ILQR` holds one ``jax.jit`` of it per
(dynamics, C, n, m, N); :class:`ILQRTracker` is the ADMM feedback layer and
:func:`solve_ilqr_baseline` the paper's baseline. Scalar systems (``n = m = 1``) work, also
when ``dynamics`` returns a 0-d array.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from ... import _jax  # noqa: F401  (float64 + the compile cache, before any tracing)
from ..problem import Problem
from .cost import ILQRGains, TrackingCost, TrackResult, admm_tracking_cost, objective_cost
from .ilqr_steps import (
    DEFAULTS,
    as_step,
    augmented_model,
    check_max_iters,
    check_options,
    cost_gradients,
    cost_hessians,
    jacobian,
    line_search,
    linearize,
    lqr_backward,
    quadratize,
    riccati,
    rollout,
    shape_error,
    tracking_cost,
)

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

STATUS = {0: "converged", 1: "max_iters", 2: "no_decrease"}
"""Why :func:`ilqr_solve` stopped (the ``status`` it returns with ``return_status=True``)."""


# ---- the solver --------------------------------------------------------------------------
def _open_loop(f, cost_fn, x0, U, X0, unroll):
    X = rollout(f, x0, U, unroll=unroll) if X0 is None else X0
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
    P=None,
    z=None,
    X0=None,
):
    """Minimise the tracking cost (module docstring) by iLQR; pure and traceable.

    ``dynamics``, ``C`` (a concrete ``[q, n]`` array), ``alphas``, ``unroll`` and
    ``return_status`` are static; ``x0: [n]``, ``U0: [N, m]`` (initial guess), ``W: [N+1, q, q]``,
    ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``, ``P: [N+1, n, n]`` and ``z: [n]`` (a cost on the
    state itself, or None), ``X0: [N+1, n]`` (the rollout of ``U0`` where the caller has it, bit
    for bit, or None: then it is rolled out here), ``max_iters`` and the float options may be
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
    alphas = check_options(tol, atol, reg_init, reg_min, reg_max, reg_factor, alphas, unroll)
    check_max_iters(max_iters)
    C, x0, U0, W, y, S, c = _checked_inputs(C, x0, U0, W, y, S, c)
    if P is not None:
        P, z = jnp.asarray(P, dtype=x0.dtype), jnp.asarray(z, dtype=x0.dtype)
    N, m = U0.shape
    n = x0.shape[0]
    ftype = x0.dtype
    if X0 is not None:
        X0 = jnp.asarray(X0, dtype=ftype)
        if X0.shape != (N + 1, n):
            raise shape_error("X0", (N + 1, n), X0.shape)
    f = as_step(dynamics, n)
    Cj = jnp.asarray(C)
    al = jnp.asarray(alphas, dtype=ftype)
    tol, atol = jnp.asarray(tol, ftype), jnp.asarray(atol, ftype)
    reg_min, reg_max, reg_factor = (jnp.asarray(v, ftype) for v in (reg_min, reg_max, reg_factor))

    Qxx, Ruu = cost_hessians(Cj, W, S, P)  # constant in (X, U): once per solve

    def backward(X, U, mu):
        """The backward pass at ``(X, U)``: ``(K, k, predicted decrease of a full step, ok)``."""
        qx, ru = cost_gradients(Cj, W, y, S, c, X, U, P, z)
        L, dV, ok = riccati(*augmented_model(jacobian(f, X, U), Qxx, qx, Ruu, ru), mu, m, unroll=unroll)
        return L[:, :, :n], L[:, :, n], -dV, ok

    ctx = _Context(f, lambda X, U: tracking_cost(Cj, W, y, S, c, X, U, P, z), backward, x0, X0, al, tol, atol,
                   reg_min, reg_max, reg_factor, unroll)
    # Iteration i = -1 is set-up, run by the loop body so that the backward pass is compiled
    # once (compile time): its line search with K = 0, k = 0 is the open-loop rollout of U0
    # (always accepted), its backward pass the one at (rollout(U0), U0).
    init = _Iterate(jnp.asarray(-1, jnp.int32), jnp.broadcast_to(x0, (N + 1, n)), U0, jnp.asarray(jnp.inf, ftype),
                    jnp.zeros((N, m, n), ftype), jnp.zeros((N, m), ftype), jnp.asarray(True),
                    jnp.asarray(reg_init, ftype), jnp.asarray(-1, jnp.int32))
    out = lax.while_loop(lambda s: (s.status < 0) & (s.i < max_iters), lambda s: _iteration(ctx, s), init)
    status = jnp.where(out.status < 0, 1, out.status).astype(jnp.int32)
    if return_status:
        return out.X, out.U, out.K, out.i, out.J, status
    return out.X, out.U, out.K, out.i, out.J


class _Iterate(NamedTuple):
    """iLQR's loop state: iteration ``i`` (-1: set-up), the trajectory and its cost, the step
    ``(K, k)`` of the last backward pass and whether it was valid, ``mu``, and the status (-1:
    running, else a key of :data:`STATUS`)."""

    i: jnp.ndarray
    X: jnp.ndarray
    U: jnp.ndarray
    J: jnp.ndarray
    K: jnp.ndarray
    k: jnp.ndarray
    ok: jnp.ndarray
    mu: jnp.ndarray
    status: jnp.ndarray


class _Context(NamedTuple):
    """What every iteration of one :func:`ilqr_solve` shares."""

    f: Callable
    cost_fn: Callable
    backward: Callable
    x0: jnp.ndarray
    X0: jnp.ndarray | None
    alphas: jnp.ndarray
    tol: jnp.ndarray
    atol: jnp.ndarray
    reg_min: jnp.ndarray
    reg_max: jnp.ndarray
    reg_factor: jnp.ndarray
    unroll: int


def _searched(ctx: _Context, s: _Iterate):
    """The line search's trajectory, its states rolled out again from its inputs: the forward
    pass computes the same states, but XLA may round them in the last bit otherwise there (its
    loop is compiled apart, the input fused into the dynamics)."""
    _, U, J, _ = line_search(ctx.f, ctx.cost_fn, s.X, s.U, s.K, s.k, ctx.alphas, unroll=ctx.unroll)
    return rollout(ctx.f, ctx.x0, U, unroll=ctx.unroll), U, J


def _iteration(ctx: _Context, s: _Iterate) -> _Iterate:
    """One iteration (rules of :func:`ilqr_solve`): the line search (at set-up, the open-loop
    rollout of ``U0``), the acceptance test and ``mu``'s update, then the backward pass at the
    trajectory it leaves."""
    def small(dec, J):
        return dec <= ctx.tol * jnp.abs(J) + ctx.atol

    setup = s.i < 0
    Xn, Un, Jn = lax.cond(
        setup,
        lambda: _open_loop(ctx.f, ctx.cost_fn, ctx.x0, s.U, ctx.X0, ctx.unroll),
        lambda: _searched(ctx, s),
    )
    acc = setup | (s.ok & (Jn < s.J))
    conv_step = acc & ~setup & small(s.J - Jn, s.J)
    X, U, J = (jnp.where(acc, new, old) for new, old in ((Xn, s.X), (Un, s.U), (Jn, s.J)))
    failed = ~acc & (s.mu >= ctx.reg_max)
    mu_dn = jnp.where(s.mu / ctx.reg_factor < ctx.reg_min, 0.0, s.mu / ctx.reg_factor)
    mu_up = jnp.minimum(jnp.maximum(s.mu * ctx.reg_factor, ctx.reg_min), ctx.reg_max)
    mu = jnp.where(setup, s.mu, jnp.where(acc, mu_dn, mu_up))
    K, k, pred, ok = ctx.backward(X, U, mu)
    conv = conv_step | (acc & ok & small(pred, J))
    status = jnp.where(conv, 0, jnp.where(failed, 2, -1)).astype(jnp.int32)
    return _Iterate(s.i + 1, X, U, J, K, k, ok, mu, status)


def _checked_inputs(C, x0, U0, W, y, S, c):
    """The solver's inputs as float arrays, shapes checked (ValueError naming the first bad one)."""
    C = np.asarray(C, dtype=float)
    if C.ndim != 2:
        raise shape_error("C", ("q", "n"), C.shape)
    q, n = C.shape
    ftype = jnp.result_type(float)
    x0 = jnp.asarray(x0, dtype=ftype)
    U0 = jnp.asarray(U0, dtype=ftype)
    W, y, S, c = (jnp.asarray(a, dtype=ftype) for a in (W, y, S, c))
    if x0.shape != (n,):
        raise shape_error("x0", (n,), x0.shape)
    if U0.ndim != 2 or U0.shape[0] < 1:
        raise shape_error("U0", ("N", "m"), U0.shape)
    N, m = U0.shape
    for what, arr, shape in (("W", W, (N + 1, q, q)), ("y", y, (N + 1, q)), ("S", S, (m, m)), ("c", c, (N, m))):
        if arr.shape != shape:
            raise shape_error(what, shape, arr.shape)
    return C, x0, U0, W, y, S, c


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
            raise shape_error("C", ("q", n), C.shape)
        opts = {**DEFAULTS, **options}
        opts["alphas"] = check_options(**{k: opts[k] for k in DEFAULTS})
        self.dynamics, self.C, self.n, self.m, self.N, self.q = dynamics, C, int(n), int(m), int(N), C.shape[0]
        self.options = opts
        self.traces = 0  # how many times the solver was traced (compiled)

        def solve_fn(x0, U0, W, y, S, c, max_iters, P=None, z=None):
            self.traces += 1
            return ilqr_solve(dynamics, C, x0, U0, W, y, S, c, max_iters, return_status=True, P=P, z=z, **opts)

        self._solve = jax.jit(solve_fn)
        # many initial states in one call (the cost and the initial guess shared); each start
        # stops on its own: vmap of a while_loop keeps a stopped start's carry unchanged
        self._solve_batch = jax.jit(jax.vmap(solve_fn, in_axes=(0,) + (None,) * 8))

    def _inputs(self, x0, cost: TrackingCost, u_init):
        n, m, N, q = self.n, self.m, self.N, self.q
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (n,) and not (n == 1 and x0.shape == ()):
            raise shape_error("x0", (n,), x0.shape)
        if u_init is None:
            U0 = np.zeros((N, m))
        else:
            U0 = np.asarray(u_init, dtype=float)
            if m == 1 and U0.shape == (N,):
                U0 = U0[:, None]
            if U0.shape != (N, m):
                raise shape_error("u_init", (N, m), U0.shape)
        W, y, S, c = (np.asarray(a, dtype=float) for a in (cost.W, cost.y, cost.S, cost.c))
        if q == 1 and y.shape == (N + 1,):
            y = y[:, None]
        if m == 1 and c.shape == (N,):
            c = c[:, None]
        for what, arr, shape in (("W", W, (N + 1, q, q)), ("y", y, (N + 1, q)), ("S", S, (m, m)), ("c", c, (N, m))):
            if arr.shape != shape:
                raise shape_error(f"cost.{what}", shape, arr.shape)
        return x0.reshape(n), U0, W, y, S, c

    def _free(self, cost: TrackingCost) -> tuple:
        """The cost on the state itself, ``(P, z)`` (``(None, None)``: none)."""
        if cost.P is None:
            return None, None
        P, z = np.asarray(cost.P, dtype=float), np.asarray(cost.z, dtype=float)
        if P.shape != (self.N + 1, self.n, self.n) or z.shape != (self.n,):
            raise shape_error("cost.P / cost.z", ((self.N + 1, self.n, self.n), (self.n,)), (P.shape, z.shape))
        return P, z

    def solve(self, x0, cost: TrackingCost, u_init=None, max_iters: int = 200) -> ILQRResult:
        """Solve from ``x0: [n]`` with initial guess ``u_init: [N, m]`` (default zeros)."""
        check_max_iters(max_iters)
        args = self._inputs(x0, cost, u_init)
        X, U, K, it, J, st = self._solve(*args, np.int32(max_iters), *self._free(cost))
        status = STATUS[int(st)]
        return ILQRResult(
            x=np.asarray(X), u=np.asarray(U), K=np.asarray(K), iterations=int(it), cost=float(J),
            converged=status == "converged", status=status,
        )

    def solve_batch(self, x0s, cost: TrackingCost, u_init=None, max_iters: int = 200) -> list[ILQRResult]:
        """:meth:`solve` from each of ``x0s: [B, n]`` in one compiled call (one compile per ``B``);
        one :class:`ILQRResult` per start, equal to its single solve's."""
        check_max_iters(max_iters)
        x0s = np.asarray(x0s, dtype=float)
        if x0s.ndim != 2 or x0s.shape[1] != self.n or x0s.shape[0] < 1:
            raise shape_error("x0s", ("B", self.n), x0s.shape)
        _, *args = self._inputs(x0s[0], cost, u_init)
        out = [np.asarray(a) for a in self._solve_batch(x0s, *args, np.int32(max_iters), *self._free(cost))]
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
        check_max_iters(max_iters)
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
