"""The dual layer: the multiplier update of ADMM, paper eq. (6c), residuals and rho.

Scaled duals ``v: [N+1, q]`` for ``r = C x`` and ``w: [N, m]`` for ``a = u`` (eq. 22)::

    v^{k+1} = v^k + C x^{k+1} - r^{k+1}
    w^{k+1} = w^k + u^{k+1} - a^{k+1}

Definitions used by every output and check of the project:

- ``primal_residual = sum_t ||C x_t - r_t||^2 (+ sum_t ||u_t - a_t||^2)``, the squared form of
  the paper's stopping rule ``||x - r||_2^2 <= 1e-2``;
- ``dual_residual = rho^2 (||r^{k+1} - r^k||^2 + ||a^{k+1} - a^k||^2)`` (Boyd et al. 2011, s^k);
- ``converged`` when both are ``<= tol``;
- ``stalled`` when the primal residual has not fallen below 0.99 of its best for
  ``stall_iters`` iterations: the constraint sets are then incompatible with the dynamics from
  this initial state (the duals grow without bound, as ADMM's do on an infeasible problem);
- residual balancing (Boyd et al. sec. 3.4.1, eq. 3.13) on the unsquared norms: ``rho *= tau``
  when ``||r_p|| > mu ||s||``, ``rho /= tau`` when ``||s|| > mu ||r_p||``; the scaled duals are
  rescaled by ``rho_old / rho_new`` so the unscaled multiplier ``rho v`` is unchanged.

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
    r0, a0: the reference (and input reference) the first dual residual is measured from.
    tol: convergence threshold on both squared residuals.
    stall_iters: iterations without progress of the primal residual that count as a stall
        (None: never).
    balance: residual-balancing on/off; ``mu``, ``tau`` its constants; ``rho_bounds`` clip it.
    """

    DEFAULT_RHO_BOUNDS = (1e-4, 1e6)

    def __init__(self, v0, w0, rho, r0, a0=None, *, tol=1e-2, balance=True, mu=10.0, tau=2.0,
                 rho_bounds=DEFAULT_RHO_BOUNDS, stall_iters=None):
        if rho <= 0:
            raise ValueError(f"rho must be positive, got {rho}")
        if tol <= 0:
            raise ValueError(f"tol must be positive, got {tol}")
        self.v = np.array(v0, dtype=float)
        self.w = None if w0 is None else np.array(w0, dtype=float)
        self.rho = float(rho)
        self.r_prev = np.array(r0, dtype=float)
        self.a_prev = None if a0 is None else np.array(a0, dtype=float)
        self.tol, self.balance, self.mu, self.tau = float(tol), bool(balance), float(mu), float(tau)
        self.rho_bounds = rho_bounds
        self.stall_iters = stall_iters
        self.best_primal, self.since_best = np.inf, 0

    def step(self, Cx, r, u=None, a=None) -> DualUpdate:
        """Eq. (6c) for iterate ``k+1``; then residual balancing of rho (duals rescaled)."""
        Cx, r = np.asarray(Cx, dtype=float), np.asarray(r, dtype=float)
        use_a = self.w is not None
        if use_a and a is None:
            raise ValueError("this dual layer carries an input reference: pass u and a")
        u_ = np.asarray(u, dtype=float) if use_a else None
        a_ = np.asarray(a, dtype=float) if use_a else None
        self.v = self.v + Cx - r
        if use_a:
            self.w = self.w + u_ - a_
        p = float(primal_residual(Cx, r, u_, a_))
        d = float(dual_residual(self.rho, r, self.r_prev, a_, self.a_prev))
        converged = p <= self.tol and d <= self.tol
        if p < STALL_FACTOR * self.best_primal:
            self.best_primal, self.since_best = p, 0
        else:
            self.since_best += 1
        stalled = bool(self.stall_iters) and not converged and self.since_best >= self.stall_iters
        self.r_prev, self.a_prev = r, a_
        if self.balance and not converged:
            new_rho = float(np.clip(balanced_rho(self.rho, p, d, self.mu, self.tau), *self.rho_bounds))
            scale = self.rho / new_rho
            self.v = self.v * scale
            if use_a:
                self.w = self.w * scale
            self.rho = new_rho
        return DualUpdate(v=self.v.copy(), w=None if self.w is None else self.w.copy(), rho=self.rho,
                          primal_residual=p, dual_residual=d, converged=converged, stalled=stalled)
