"""The dual layer: the multiplier update of ADMM, paper eq. (6c), residuals and rho.

Scaled duals ``v: [N+1, q]`` for ``r = C x`` and ``w: [N, m]`` for ``a = u`` (eq. 22)::

    v^{k+1} = v^k + C x^{k+1} - h^{k+1}          h^{k+1} = alpha r^{k+1} + (1 - alpha) C x^k
    w^{k+1} = w^k + u^{k+1} - h_a^{k+1}        h_a^{k+1} = alpha a^{k+1} + (1 - alpha) u^k

Over-relaxation (Boyd et al. 2011, sec. 3.4.3, with ``alpha = relax``). Boyd writes
ADMM for ``f(x) + g(z)``, ``A x + B z = c`` with x first and relaxes the *first* block:
``A x^{k+1} -> alpha A x^{k+1} - (1 - alpha)(B z^k - c)`` in the z- and dual updates. Here the
first block is the planner's ``r`` (6a), the second the tracker's ``x`` (6b), the constraint
``r - C x = 0`` (``A = I``, ``B = -C``, ``c = 0``, Boyd's scaled dual ``= -v``), so the relaxed
quantity is the planner's *output*: ``h^{k+1} = alpha r^{k+1} + (1 - alpha) C x^k`` (the new
reference mixed with the *previous* tracker output), and it replaces ``r^{k+1}`` in the
tracker's target (6b: ``C x -> h^{k+1} - v^k``) and in the dual update (6c) above. The planner's
input (6a: ``C x^k + v^k``) and the reference ``r`` itself (constraint sets, residuals, the
returned answer) are unchanged. ``alpha = 1`` is the paper's ADMM exactly (bit for bit). The
first iteration of a solve is not relaxed (:func:`relax_at`).

Definitions used by every output and check of the project:

- ``primal_residual = sum_t ||C x_t - r_t||^2 (+ sum_t ||u_t - a_t||^2)``, the squared form of
  the paper's stopping rule ``||x - r||_2^2 <= 1e-2``;
- ``dual_residual = rho^2 (||r^{k+1} - r^k||^2 + ||a^{k+1} - a^k||^2)`` (Boyd et al. 2011, s^k);
- ``converged`` when both are ``<= tol``;
- ``stalled`` when the primal residual has not fallen below 0.99 of its best for
  ``stall_iters`` iterations: the constraint sets are then incompatible with the dynamics from
  this initial state (the duals grow without bound, as ADMM's do on an infeasible problem);
- residual balancing (``rho_rule="balance"``, Boyd et al. sec. 3.4.1, eq. 3.13) on the unsquared
  norms: ``rho *= tau`` when ``||r_p|| > mu ||s||``, ``rho /= tau`` when ``||s|| > mu ||r_p||``;
- the spectral rule (``rho_rule="spectral"``, Xu, Figueiredo & Goldstein 2017, AADMM)
  in the notation above (``A = I``, ``B = -C``; unscaled multipliers ``lambda = rho v``):
  every ``T_f = spectral_every`` iterations, with ``Delta`` the change since the last update
  (iteration ``k0``), the intermediate multiplier ``lambda_hat^{k+1} = rho (v^k + C x^k - r^{k+1})``
  (``= grad C_x(r^{k+1})``, the planner's optimality condition) and ``lambda^{k+1} = rho v^{k+1}``::

      dh = Delta r,  dlh = Delta lambda_hat          dg = -C Delta x,  dl = Delta lambda
      a_SD = <dlh,dlh>/<dh,dlh>  a_MG = <dh,dlh>/<dh,dh>  a = a_MG if 2 a_MG > a_SD else a_SD - a_MG/2
      (b_SD, b_MG, b likewise from dg, dl)
      a_cor = <dh,dlh>/(|dh||dlh|),  b_cor = <dg,dl>/(|dg||dl|)
      rho <- sqrt(a b) if a_cor > eps and b_cor > eps, a if only a_cor > eps, b if only b_cor > eps,
             else residual balancing's rho (above)                     (eps = spectral_cor = 0.2)

  (with ``a = u`` the ``a``/``u``/``w`` parts are stacked onto ``r``/``C x``/``v``). Xu et al.
  keep rho where neither estimate is trusted; here residual balancing decides then (a safeguard:
  where the tracker stops moving, e.g. against an active corridor, ``Delta x = 0`` and the
  spectral rule alone would hold a rho too small to close the primal residual);
- a spectral update changes rho by at most a factor ``spectral_step`` (a safeguard: on the
  nonconvex low-order quadrotor one estimate jumped rho 40-fold, to where ``r`` just follows
  ``x`` and the residuals close short of the goal);
- either rule's rho is clipped to ``rho_bounds`` and the scaled duals are rescaled by
  ``rho_old / rho_new`` so the unscaled multiplier ``rho v`` is unchanged.

The step itself is one pure function, :func:`dual_step` (named state :class:`DualState` in, new
state out), written once with the array module as an argument: NumPy in the layered loop and the
dual node (:class:`DualLayer` holds the state; no JAX dispatch per iteration), ``jax.numpy`` inside
the fused loop's ``jax.jit``; the same operations in the same order, so the two cannot drift.

The rest of one iteration is here too, each written once for both array modules and called by the
layered loop (:func:`~.admm.solve_admm`), the fused one (:mod:`.fused`) and the three nodes:

- :func:`make_dual_layer`, :func:`initial_reference`: a solve's dual layer at iteration 0 and its ``C x^0``;
- :func:`planner_input`: the r-update's input ``(y_r, y_a) = (C x^k + v^k, u^k + w^k)`` (6a);
- :func:`tracker_costs`: the (x, u)-update's cost arrays (6b) toward ``(h, h_a)``;
- :func:`oracle_count`: the paper's count ``sum_k (1 + i_k)``;
- :func:`finished`, :func:`continues`, :func:`past_deadline`: the stop rules (the iteration limit,
  the stall rule, non-finite residuals and a request's deadline, which only the graph's dual node
  has; convergence is :func:`dual_step`'s).

This module imports NumPy only (no JAX at import: ``xp=jax.numpy`` is the caller's), so a
process that runs the NumPy forms (the dual node) need not load JAX.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .options import ADMMOptions, stall_iters
from .problem import Problem

__all__ = ["RHO_MIN", "STALL_FACTOR", "STALL_NEVER", "balanced_rho", "continues", "dual_residual", "dual_step",
           "DualLayer", "DualOutcome", "DualSettings", "DualState", "DualUpdate", "finished", "oracle_count",
           "initial_reference", "make_dual_layer", "past_deadline", "planner_input", "primal_residual", "relax_at",
           "relaxed", "spectral_rho", "SpectralMemory", "tracker_costs"]


STALL_FACTOR = 0.99
"""Progress that resets the stall count: the primal residual below 0.99 of its best."""


def primal_residual(Cx, r, u=None, a=None):
    """``sum_t ||C x_t - r_t||^2 (+ sum_t ||u_t - a_t||^2)``."""
    res = ((Cx - r) ** 2).sum()
    if a is not None:
        res = res + ((u - a) ** 2).sum()
    return res


def dual_residual(rho, r_new, r_old, a_new=None, a_old=None):
    """``rho^2 (||r^{k+1} - r^k||^2 + ||a^{k+1} - a^k||^2)``."""
    change = ((r_new - r_old) ** 2).sum()
    if a_new is not None:
        change = change + ((a_new - a_old) ** 2).sum()
    return rho**2 * change


def relax_at(alpha, k):
    """The relaxation of iteration ``k`` (1-based): none at ``k = 1``, ``alpha`` after. The first
    ``C x^0`` is the initial guess, not a tracker's answer; relaxing toward it kicks a warm
    start (a receding-horizon re-solve from the shifted plan) off an iterate that would converge
    at once (measured: cart-pole MPC re-solves 1.5 -> 5.2 iterations, and overruns)."""
    return 1.0 if k <= 1 else alpha


def relaxed(alpha, new, prev):
    """Over-relaxation: ``alpha * new + (1 - alpha) * prev`` (``h = alpha r^{k+1} + (1 - alpha) C x^k``)."""
    return alpha * new + (1.0 - alpha) * prev


def _dot(a, b):
    return sum((x * y).sum() for x, y in zip(a, b))


def spectral_rho(rho, dh, dlh, dg, dl, eps_cor=0.2, fallback=None, xp=np):
    """Xu et al. (2017) spectral penalty from the changes since the last update (see above).

    ``dh, dlh, dg, dl`` are tuples of arrays (the ``r`` and ``a`` parts); returns the new rho
    (unclipped); where neither curvature is correlated, ``fallback`` (default: ``rho``, Xu's
    rule). Safe where a denominator is zero: that curvature then counts as uncorrelated.
    """
    def safe(x):  # a positive denominator: the branch it feeds is only used where x > 0
        return xp.where(x > 0, x, 1.0)

    hl, hh, ll = _dot(dh, dlh), _dot(dh, dh), _dot(dlh, dlh)
    gl, gg, l2 = _dot(dg, dl), _dot(dg, dg), _dot(dl, dl)
    a_cor = hl / safe(xp.sqrt(hh * ll))
    b_cor = gl / safe(xp.sqrt(gg * l2))
    a_ok, b_ok = (a_cor > eps_cor) & (hl > 0), (b_cor > eps_cor) & (gl > 0)
    a_sd, a_mg = ll / safe(hl), hl / safe(hh)
    b_sd, b_mg = l2 / safe(gl), gl / safe(gg)
    a = xp.where(2.0 * a_mg > a_sd, a_mg, a_sd - 0.5 * a_mg)
    b = xp.where(2.0 * b_mg > b_sd, b_mg, b_sd - 0.5 * b_mg)
    both = xp.sqrt(xp.where(a_ok & b_ok, a * b, 1.0))
    return xp.where(a_ok & b_ok, both, xp.where(a_ok, a, xp.where(b_ok, b, rho if fallback is None else fallback)))


def balanced_rho(rho, primal_sq, dual_sq, mu=10.0, tau=2.0, xp=np):
    """Boyd et al. eq. (3.13) on the unsquared residual norms; returns the new rho."""
    rp, s = xp.sqrt(primal_sq), xp.sqrt(dual_sq)
    return xp.where(rp > mu * s, rho * tau, xp.where(s > mu * rp, rho / tau, rho))


STALL_NEVER = 2**30
"""``stall_iters`` of :class:`DualSettings` where the stall rule is off."""
RHO_MIN = 1e-4
"""Lower bound of rho under either rule (the upper one is ``ADMMOptions.rho_max``)."""


class DualSettings(NamedTuple):
    """What the dual step reads of :class:`~.options.ADMMOptions` (:meth:`of`); Python scalars in
    the layered loop, arrays (traced) in the fused one."""

    tol: float
    balance: bool
    spectral: bool
    mu: float
    tau: float
    rho_lo: float
    rho_hi: float
    stall_iters: int
    relax: float
    spectral_every: int
    spectral_cor: float
    spectral_step: float

    @classmethod
    def of(cls, options: ADMMOptions, stall_iters: int | None = None) -> "DualSettings":
        """The settings of ``options``; ``stall_iters`` None: no stall rule (see ``options.stall_iters``)."""
        return cls(float(options.tol), bool(options.balance_rho), options.rho_rule == "spectral", float(options.mu),
                   float(options.tau), RHO_MIN, float(options.rho_max),
                   STALL_NEVER if stall_iters is None else int(stall_iters), float(options.relax),
                   int(options.spectral_every), float(options.spectral_cor), float(options.spectral_step))


class SpectralMemory(NamedTuple):
    """The spectral rule's ``(r, lambda_hat, C x, lambda)`` at its last update ``k0``, each a
    stack: ``(r_part,)`` or ``(r_part, a_part)`` with an input reference."""

    r: tuple
    lam_hat: tuple
    cx: tuple
    lam: tuple


class DualState(NamedTuple):
    """The dual layer after ``k`` iterations: scaled duals ``v: [N+1, q]``, ``w: [N, m]`` (None
    without an input reference), ``rho``; the last ``r``, ``a`` (the dual residual's reference)
    and ``C x``, ``u`` (the relaxation's); the stall rule's best primal residual and the
    iterations since; the spectral rule's memory."""

    k: int
    v: np.ndarray
    w: np.ndarray | None
    rho: float
    r_prev: np.ndarray
    a_prev: np.ndarray | None
    cx_prev: np.ndarray
    u_prev: np.ndarray | None
    best: float
    since: int
    k0: SpectralMemory

    @classmethod
    def initial(cls, v0, w0, rho, r0, a0=None) -> "DualState":
        """Iteration 0: duals ``v0``, ``w0``, penalty ``rho``; ``r0 = C x^0`` (and ``a0 = u^0``) are
        also the ``C x^0``, ``u^0`` of the first relaxation."""
        lam0 = _stack(v0, w0, rho)
        ref0 = _stack(r0, a0)
        return cls(0, v0, w0, rho, r0, a0, r0, a0, np.inf, 0, SpectralMemory(ref0, lam0, ref0, lam0))


class DualOutcome(NamedTuple):
    """One step's residuals (at the old rho) and stop flags (``non_finite``: a residual is NaN or
    infinite: the iterates diverged, the solve ends)."""

    primal_residual: float
    dual_residual: float
    converged: bool
    stalled: bool
    non_finite: bool


def _stack(a, b, scale=1.0):
    return (scale * a,) if b is None else (scale * a, scale * b)


def _where(cond, a, b, xp):
    """``xp.where(cond, a, b)`` leaf by leaf through tuples (named ones too); None stays None."""
    if a is None:
        return None
    if isinstance(a, tuple):
        leaves = [_where(cond, x, y, xp) for x, y in zip(a, b)]
        return type(a)(*leaves) if hasattr(a, "_fields") else tuple(leaves)
    return xp.where(cond, a, b)


def _if(cond, then, other, xp):
    """``then()`` where ``cond`` holds, else ``other()``: a Python branch on NumPy (one side runs),
    ``where`` of both sides, leaf by leaf, under ``jax.numpy``."""
    if xp is np:
        return then() if cond else other()
    return _where(cond, then(), other(), xp)


def dual_step(s: DualState, Cx, r, u, a, cfg: DualSettings, xp=np) -> tuple[DualState, DualOutcome]:
    """Eq. (6c) for iteration ``k = s.k + 1``, over-relaxed from ``k = 2`` on, then rho's rule
    (duals rescaled by ``rho_old / rho_new``); see the module docstring.

    Args:
      s: the state after ``k - 1`` iterations.
      Cx: ``C x^k [N+1, q]``, r: ``r^k [N+1, q]``; u: ``u^k [N, m]``, a: ``a^k [N, m]`` (both
        None without an input reference).
      cfg: :meth:`DualSettings.of` the options.
      xp: ``numpy`` or ``jax.numpy``.

    Returns:
      ``(state after k iterations, outcome of iteration k)``.
    """
    use_a = s.w is not None
    k = s.k + 1
    lam_hat = _stack(s.v + s.cx_prev - r, (s.w + s.u_prev - a) if use_a else None, s.rho)
    alpha = _if(k <= 1, lambda: 1.0, lambda: cfg.relax, xp)  # relax_at
    v = s.v + Cx - relaxed(alpha, r, s.cx_prev)
    w = (s.w + u - relaxed(alpha, a, s.u_prev)) if use_a else None
    p = primal_residual(Cx, r, u, a) if use_a else primal_residual(Cx, r)
    d = dual_residual(s.rho, r, s.r_prev, a, s.a_prev) if use_a else dual_residual(s.rho, r, s.r_prev)
    conv = xp.logical_and(p <= cfg.tol, d <= cfg.tol)
    progress = p < STALL_FACTOR * s.best
    best = _if(progress, lambda: p, lambda: s.best, xp)
    since = _if(progress, lambda: 0 * s.since, lambda: s.since + 1, xp)
    stalled = xp.logical_and(xp.logical_not(conv), since >= cfg.stall_iters)
    apply = xp.logical_and(xp.logical_and(cfg.balance, xp.logical_not(conv)),
                           xp.logical_or(xp.logical_not(cfg.spectral), k % cfg.spectral_every == 0))
    ref, cx, lam = _stack(r, a if use_a else None), _stack(Cx, u if use_a else None), _stack(v, w, s.rho)

    def spectral():
        changes = (tuple(x - y for x, y in zip(ref, s.k0.r)), tuple(x - y for x, y in zip(lam_hat, s.k0.lam_hat)),
                   tuple(y - x for x, y in zip(cx, s.k0.cx)), tuple(x - y for x, y in zip(lam, s.k0.lam)))
        rho = spectral_rho(s.rho, *changes, cfg.spectral_cor, balanced(), xp=xp)
        return xp.clip(rho, s.rho / cfg.spectral_step, s.rho * cfg.spectral_step)

    def balanced():
        return balanced_rho(s.rho, p, d, cfg.mu, cfg.tau, xp=xp)

    new_rho = _if(apply, lambda: xp.clip(_if(cfg.spectral, spectral, balanced, xp), cfg.rho_lo, cfg.rho_hi),
                  lambda: s.rho, xp)
    k0 = _if(xp.logical_and(apply, cfg.spectral), lambda: SpectralMemory(ref, lam_hat, cx, lam), lambda: s.k0, xp)
    scale = s.rho / new_rho
    state = DualState(k, v * scale, None if w is None else w * scale, new_rho, r, a, Cx, u, best, since, k0)
    bad = xp.logical_not(xp.logical_and(xp.isfinite(p), xp.isfinite(d)))
    return state, DualOutcome(p, d, conv, stalled, bad)


def planner_input(Cx, v, u=None, w=None):
    """The r-update's input (6a): ``(y_r, y_a) = (C x^k + v^k, u^k + w^k)``, ``y_r [N+1, q]``,
    ``y_a [N, m]`` (None without an input reference, ``w`` None)."""
    return Cx + v, (None if w is None else u + w)


def tracker_costs(rho, h, v, R, u_ref, N: int, h_a=None, w=None, xp=np):
    """The (x, u)-update's cost (6b, with eqs. 21-22) in tracking form, toward the over-relaxed
    ``h [N+1, q]`` (and ``h_a [N, m]``)::

        sum_t ||C x_t - y_t||^2_{W_t} + sum_t ||u_t - c_t||^2_S
        W_t = rho/2 I_q,  y = h - v,  S = R (+ rho/2 I_m),  c_t = S^{-1} (R u_ref (+ rho/2 (h_a,t - w_t)))

    (up to a constant). ``R [m, m]``, ``u_ref [m]``; ``h_a``, ``w`` None without an input
    reference. Returns ``(W [N+1, q, q], y [N+1, q], S [m, m], c [N, m])``."""
    q, m = h.shape[-1], R.shape[-1]
    W = xp.broadcast_to(0.5 * rho * xp.eye(q), (N + 1, q, q))
    base = xp.broadcast_to(R @ u_ref, (N, m))
    if h_a is None:
        S, rhs = R, base
    else:
        S = R + 0.5 * rho * xp.eye(m)
        rhs = base + 0.5 * rho * (h_a - w)
    return W, h - v, S, xp.linalg.solve(S, rhs.T).T


def oracle_count(calls, tracker_iterations):
    """The paper's oracle count after one more iteration: ``calls + 1 + i_k`` (one r-update, ``i_k``
    tracker iterations: 1 for the exact linear solve)."""
    return calls + 1 + tracker_iterations


def past_deadline(now: float, t_last: float, deadline: float | None) -> bool:
    """A request's time budget (the graph's dual node): another iteration as long as the last one
    (``now - t_last``, seconds) would end after ``deadline`` (a time like ``now``; None: none)."""
    return deadline is not None and now + (now - t_last) > deadline


def finished(k, max_iters, stalled, non_finite, late=False, xp=np):
    """Iteration ``k`` (1-based) ends the solve whether or not it converged: the iteration limit
    ``k >= max_iters``, the stall rule, non-finite residuals, or (the graph's) deadline ``late``."""
    return xp.logical_or(xp.logical_or(k >= max_iters, stalled), xp.logical_or(non_finite, late))


def continues(k, max_iters, converged, stalled, non_finite, late=False, xp=np):
    """Another iteration follows iteration ``k``: neither converged nor :func:`finished`."""
    return xp.logical_not(xp.logical_or(converged, finished(k, max_iters, stalled, non_finite, late, xp=xp)))


@dataclass(frozen=True)
class DualUpdate:
    """One dual step's outcome: the new duals and rho, and the residuals at the old rho."""

    v: np.ndarray
    w: np.ndarray | None
    rho: float
    primal_residual: float
    dual_residual: float
    converged: bool
    stalled: bool = False
    non_finite: bool = False


def _as_array(x):
    return None if x is None else np.array(x, dtype=float)


class DualLayer:
    """The dual layer of the layered loop and the dual node: a :class:`DualState` and
    :func:`dual_step` on NumPy arrays.

    Args:
      v0, w0: initial scaled duals (``w0`` None without an input reference).
      rho: initial penalty.
      r0, a0: ``C x^0`` (and ``u^0``): the reference the first dual residual is measured from and
        the previous iterate of the first relaxation; ``r0`` None: set by :meth:`begin` before the first
        step (:attr:`awaiting` until then).
      settings: :meth:`DualSettings.of` the options (every setting comes from there).
    """

    def __init__(self, v0, w0, rho, r0, a0, settings: DualSettings):
        if not (np.isfinite(rho) and rho > 0):
            raise ValueError(f"rho must be positive and finite, got {rho}")
        v0, w0 = _as_array(v0), _as_array(w0)
        self.awaiting = r0 is None  # C x^0 still to come (begin)
        if self.awaiting:  # until begin: NaN, which no step could take for an iterate
            r0, a0 = np.full_like(v0, np.nan), None if w0 is None else np.full_like(w0, np.nan)
        self.state = DualState.initial(v0, w0, float(rho), _as_array(r0), _as_array(a0))
        self.settings = settings

    def begin(self, r0, a0=None) -> None:
        """Iteration 0's ``C x^0`` (and ``u^0``, :func:`initial_reference`) of a layer built without them,
        before its first step: the dual node's come with the tracker's ``Trajectory(s, 0)``."""
        if self.state.k:
            raise ValueError("DualLayer.begin: the layer has already stepped")
        s = self.state
        self.state = DualState.initial(s.v, s.w, s.rho, _as_array(r0), _as_array(a0))
        self.awaiting = False

    @property
    def v(self) -> np.ndarray:
        return self.state.v

    @property
    def w(self) -> np.ndarray | None:
        return self.state.w

    @property
    def rho(self) -> float:
        return float(self.state.rho)

    @property
    def k(self) -> int:
        return self.state.k

    @property
    def rho_bounds(self) -> tuple[float, float]:
        return self.settings.rho_lo, self.settings.rho_hi

    def step(self, Cx, r, u=None, a=None) -> DualUpdate:
        """:func:`dual_step` for the next iteration."""
        use_a = self.state.w is not None
        if self.awaiting:
            raise ValueError("this dual layer has no C x^0 yet: begin() first")
        if use_a and a is None:
            raise ValueError("this dual layer carries an input reference: pass u and a")
        arr = lambda x: np.asarray(x, dtype=float)  # noqa: E731
        self.state, out = dual_step(self.state, arr(Cx), arr(r), arr(u) if use_a else None,
                                    arr(a) if use_a else None, self.settings)
        s = self.state
        return DualUpdate(v=s.v.copy(), w=None if s.w is None else s.w.copy(), rho=float(s.rho),
                          primal_residual=float(out.primal_residual), dual_residual=float(out.dual_residual),
                          converged=bool(out.converged), stalled=bool(out.stalled),
                          non_finite=bool(out.non_finite))


def initial_reference(problem: Problem, x0_traj, u0) -> tuple:
    """``(r^0, a^0) = (C x^0, u^0)`` (``a^0`` None without an input reference): what the first dual
    residual is measured from and the first relaxation's previous iterate."""
    a0 = np.asarray(u0, dtype=float) if problem.has_input_reference else None
    return np.asarray(x0_traj) @ np.asarray(problem.C, dtype=float).T, a0


def make_dual_layer(problem: Problem, options: ADMMOptions, x0_traj, u0, start=None) -> DualLayer:
    """The dual layer at iteration 0: ``v^0 = w^0 = 0`` and ``rho^0 = options.rho`` (or the warm
    ``start``, a :class:`~.result.DualStart`), residuals measured from ``r^0 = C x^0`` (and ``a^0 = u^0``,
    :func:`initial_reference`), every setting from ``options`` (:meth:`DualSettings.of`); the layered
    loop's and the dual node's. ``x0_traj`` None: ``C x^0`` comes later, by :meth:`DualLayer.begin` (the
    dual node publishes ``Dual(s, 0)`` before the tracker's ``x^0`` is in)."""
    use_a = problem.has_input_reference
    u0 = np.asarray(u0, dtype=float)
    v0 = np.zeros((problem.N + 1, problem.q)) if start is None else start.v
    w0 = (np.zeros_like(u0) if start is None or start.w is None else start.w) if use_a else None
    r0, a0 = (None, None) if x0_traj is None else initial_reference(problem, x0_traj, u0)
    return DualLayer(v0, w0, options.rho if start is None else start.rho, r0, a0,
                     DualSettings.of(options, stall_iters(problem, options)))
