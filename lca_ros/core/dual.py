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

The functions use array operators only, so they run on NumPy arrays (the layered path and the
dual node) and inside ``jax.jit`` (the fused loop) alike; ``xp`` picks ``where``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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


RHO_RULES = ("balance", "spectral")


def balanced_rho(rho, primal_sq, dual_sq, mu=10.0, tau=2.0, xp=np):
    """Boyd et al. eq. (3.13) on the unsquared residual norms; returns the new rho."""
    rp, s = xp.sqrt(primal_sq), xp.sqrt(dual_sq)
    return xp.where(rp > mu * s, rho * tau, xp.where(s > mu * rp, rho / tau, rho))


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


class DualLayer:
    """The dual layer's state across iterations (``v``, ``w``, ``rho``, the last ``r``, ``a``).

    Parameters
    ----------
    v0, w0: initial scaled duals (``w0`` None without an input reference).
    rho: initial penalty.
    r0, a0: the reference (and input reference) the first dual residual is measured from; they
        are ``C x^0`` and ``u^0``, so they are also the ``C x^0``, ``u^0`` of the first relaxation.
    tol: convergence threshold on both squared residuals.
    stall_iters: iterations without progress of the primal residual that count as a stall
        (None: never).
    balance: rho adaptation on/off; ``rho_rule`` which one ("balance": ``mu``, ``tau``;
        "spectral": ``spectral_every``, ``spectral_cor``, ``spectral_step``); ``rho_bounds`` clip it.
    relax: the over-relaxation ``alpha`` (1: none).
    """

    DEFAULT_RHO_BOUNDS = (1e-4, 1e6)

    def __init__(self, v0, w0, rho, r0, a0=None, *, tol=1e-2, balance=True, mu=10.0, tau=2.0,
                 rho_bounds=DEFAULT_RHO_BOUNDS, stall_iters=None, relax=1.0, rho_rule="balance",
                 spectral_every=2, spectral_cor=0.2, spectral_step=np.inf):
        if rho <= 0:
            raise ValueError(f"rho must be positive, got {rho}")
        if tol <= 0:
            raise ValueError(f"tol must be positive, got {tol}")
        if rho_rule not in RHO_RULES:
            raise ValueError(f"rho_rule must be one of {RHO_RULES}, got {rho_rule!r}")
        self.v = np.array(v0, dtype=float)
        self.w = None if w0 is None else np.array(w0, dtype=float)
        self.rho = float(rho)
        self.r_prev = np.array(r0, dtype=float)
        self.a_prev = None if a0 is None else np.array(a0, dtype=float)
        self.cx_prev, self.u_prev = self.r_prev, self.a_prev
        self.tol, self.balance, self.mu, self.tau = float(tol), bool(balance), float(mu), float(tau)
        self.rho_bounds = rho_bounds
        self.stall_iters = stall_iters
        self.best_primal, self.since_best = np.inf, 0
        self.relax, self.rho_rule = float(relax), rho_rule
        self.spectral_every, self.spectral_cor = int(spectral_every), float(spectral_cor)
        self.spectral_step = float(spectral_step)
        self.k = 0
        lam0 = self._stack(self.v, self.w, self.rho)
        # (r, lambda_hat, C x, lambda) at the last spectral update k0 (iteration 0 at first)
        self.k0_state = (self._stack(self.r_prev, self.a_prev), lam0, self._stack(self.cx_prev, self.u_prev), lam0)

    @staticmethod
    def _stack(a, b, scale=1.0):
        return (scale * a,) if b is None else (scale * a, scale * b)

    def step(self, Cx, r, u=None, a=None) -> DualUpdate:
        """Eq. (6c) for iterate ``k+1`` (over-relaxed); then rho's rule (duals rescaled)."""
        Cx, r = np.asarray(Cx, dtype=float), np.asarray(r, dtype=float)
        use_a = self.w is not None
        if use_a and a is None:
            raise ValueError("this dual layer carries an input reference: pass u and a")
        u_ = np.asarray(u, dtype=float) if use_a else None
        a_ = np.asarray(a, dtype=float) if use_a else None
        self.k += 1
        lam_hat = self._stack(self.v + self.cx_prev - r, (self.w + self.u_prev - a_) if use_a else None, self.rho)
        alpha = relax_at(self.relax, self.k)
        self.v = self.v + Cx - relaxed(alpha, r, self.cx_prev)
        if use_a:
            self.w = self.w + u_ - relaxed(alpha, a_, self.u_prev)
        p = float(primal_residual(Cx, r, u_, a_))
        d = float(dual_residual(self.rho, r, self.r_prev, a_, self.a_prev))
        converged = p <= self.tol and d <= self.tol
        if p < STALL_FACTOR * self.best_primal:
            self.best_primal, self.since_best = p, 0
        else:
            self.since_best += 1
        stalled = bool(self.stall_iters) and not converged and self.since_best >= self.stall_iters
        self.r_prev, self.a_prev = r, a_
        self.cx_prev, self.u_prev = Cx, u_
        new_rho = self.rho
        if self.balance and not converged and self.rho_rule == "balance":
            new_rho = float(np.clip(balanced_rho(self.rho, p, d, self.mu, self.tau), *self.rho_bounds))
        elif self.balance and not converged and self.k % self.spectral_every == 0:
            rh, lh0, cx0, l0 = self.k0_state
            rk, cxk = self._stack(r, a_), self._stack(Cx, u_)
            lam = self._stack(self.v, self.w, self.rho)
            spec = spectral_rho(
                self.rho, tuple(x - y for x, y in zip(rk, rh)), tuple(x - y for x, y in zip(lam_hat, lh0)),
                tuple(y - x for x, y in zip(cxk, cx0)), tuple(x - y for x, y in zip(lam, l0)),
                self.spectral_cor, balanced_rho(self.rho, p, d, self.mu, self.tau))
            spec = np.clip(spec, self.rho / self.spectral_step, self.rho * self.spectral_step)
            new_rho = float(np.clip(spec, *self.rho_bounds))
            self.k0_state = (rk, lam_hat, cxk, lam)
        if new_rho != self.rho:
            scale = self.rho / new_rho
            self.v = self.v * scale
            if use_a:
                self.w = self.w * scale
            self.rho = new_rho
        return DualUpdate(v=self.v.copy(), w=None if self.w is None else self.w.copy(), rho=self.rho,
                          primal_residual=p, dual_residual=d, converged=converged, stalled=stalled)
