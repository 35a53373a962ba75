"""The fused fast path: the whole ADMM loop of :mod:`.admm` as one ``jax.jit``.

When the r-update has the closed form of :func:`~.planner.closed_form_r` (no constraint set)
and the tracker is iLQR, all three layers are pure array code, so the loop runs inside one
``lax.while_loop``: the same planner (eq. 6a), the same :func:`~.tracker.ilqr.ilqr_solve`
(eq. 6b), the same over-relaxation, dual update and rho rule (eq. 6c), with no Python between
iterations. (No stall rule: without constraint sets the r-update can always meet x.)
It is compiled once per (dynamics, C, n, m, N, history capacity); ``x0``, the
costs, ``rho``, ``tol``, ``max_iters``, ``tracker_iters``, ``relax`` and the rho rule are traced, so a new initial
state never recompiles. The layered path stays the reference (the node graph runs it); the
tests hold the two to 1e-6.
"""

from __future__ import annotations

from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .dual import balanced_rho, dual_residual, primal_residual, relaxed, spectral_rho
from .planner import closed_form_r
from .problem import Problem
from .tracker.ilqr import ilqr_solve


def eligible(problem: Problem) -> bool:
    """Closed-form planner and an iLQR tracker (a nonlinear or low-order problem)."""
    return problem.planner_is_closed_form and not (problem.is_linear and problem.full_order)


def _capacity(max_iters: int) -> int:
    """History arrays are sized to the next power of two, so most max_iters share a compile."""
    return max(64, 1 << (int(max_iters) - 1).bit_length())


@lru_cache(maxsize=32)
def _compiled(dynamics, C_bytes: bytes, q: int, n: int, m: int, N: int, cap: int):
    C = np.frombuffer(C_bytes, dtype=float).reshape(q, n)
    Cj = jnp.asarray(C)

    def run(x0, U0, V0, Q, g, R, u_ref, rho0, tol, max_iters, tracker_iters, tracker_tol, balance, mu, tau, rho_lo, rho_hi,
            relax, spectral, spectral_every, spectral_cor, spectral_step):
        from .tracker.ilqr import rollout

        X0 = rollout(dynamics, x0, U0)
        r0 = Cj @ x0
        W_unit = jnp.broadcast_to(0.5 * jnp.eye(q), (N + 1, q, q))
        c = jnp.broadcast_to(u_ref, (N, m))
        hist = jnp.full((4, cap), jnp.nan)
        # (r, lambda_hat, C x, lambda) at the spectral rule's last update (see .dual)
        k0_state = (X0 @ Cj.T, rho0 * V0, X0 @ Cj.T, rho0 * V0)
        init = (jnp.int32(0), X0, U0, X0 @ Cj.T, V0, rho0, jnp.asarray(False),
                jnp.int32(0), X0 @ Cj.T, jnp.zeros((N, m, n)), jnp.asarray(0.0), jnp.asarray(0.0), hist, k0_state)

        def cond(s):
            k, conv = s[0], s[6]
            return (k < max_iters) & ~conv

        def body(s):
            k, X, U, r_prev, v, rho, _, oracle, _, _, _, _, hist, k0_state = s
            CXk = X @ Cj.T
            r = closed_form_r(Q, g, CXk + v, rho, r0, xp=jnp)                            # (6a)
            h = relaxed(jnp.where(k == 0, 1.0, relax), r, CXk)                            # over-relaxation (k >= 2)
            X, U, K, iters, _ = ilqr_solve(dynamics, C, x0, U, rho * W_unit, h - v, R, c,  # (6b)
                                           tracker_iters, tol=tracker_tol)
            CX = X @ Cj.T
            lam_hat = rho * (v + CXk - r)
            v = v + CX - h                                                                 # (6c)
            p = primal_residual(CX, r)
            d = dual_residual(rho, r, r_prev)
            conv = (p <= tol) & (d <= tol)
            rk0, lh0, cx0, l0 = k0_state
            spectral_now = spectral & ((k + 1) % spectral_every == 0)
            bal = balanced_rho(rho, p, d, mu, tau, xp=jnp)
            candidate = jnp.where(spectral, spectral_rho(rho, (r - rk0,), (lam_hat - lh0,), (cx0 - CX,),
                                                         (rho * v - l0,), spectral_cor, bal, xp=jnp), bal)
            candidate = jnp.where(spectral, jnp.clip(candidate, rho / spectral_step, rho * spectral_step), candidate)
            apply = balance & ~conv & (~spectral | spectral_now)
            new_rho = jnp.where(apply, jnp.clip(candidate, rho_lo, rho_hi), rho)
            k0_state = jax.tree_util.tree_map(lambda new, old: jnp.where(apply & spectral, new, old),
                                              (r, lam_hat, CX, rho * v), k0_state)
            v = v * (rho / new_rho)
            hist = hist.at[:, k].set(jnp.stack([p, d, rho, iters.astype(float)]))
            return (k + 1, X, U, r, v, new_rho, conv, oracle + 1 + iters, r, K, p, d, hist, k0_state)

        return lax.while_loop(cond, body, init)

    return jax.jit(run)


def solve_fused(problem: Problem, options, u_init=None, dual_start=None):
    """Run the fused loop; returns the same :class:`~.admm.SolveResult` as ``solve_admm``."""
    import time

    from .admm import SolveResult, initial_guess
    from .dual import DualLayer
    from .tracker import ILQRGains

    if not eligible(problem):
        raise ValueError(f"{problem.name}: the fused path needs a closed-form planner and an iLQR tracker")
    start = time.perf_counter()
    _, U0 = initial_guess(problem, u_init)
    C = np.ascontiguousarray(problem.C, dtype=float)
    cap = _capacity(options.max_iters)
    run = _compiled(problem.dynamics, C.tobytes(), problem.q, problem.n, problem.m, problem.N, cap)
    bounds = DualLayer.DEFAULT_RHO_BOUNDS
    V0 = np.zeros((problem.N + 1, problem.q)) if dual_start is None else np.asarray(dual_start.v, float)
    rho0 = float(options.rho) if dual_start is None else float(dual_start.rho)
    out = run(np.asarray(problem.x0, float), U0, V0, np.asarray(problem.Q, float), np.asarray(problem.goal_ref, float),
              np.asarray(problem.R, float), np.asarray(problem.u_ref, float), rho0, float(options.tol),
              np.int32(options.max_iters), np.int32(options.tracker_iters), float(options.tracker_tol),
              bool(options.balance_rho),
              float(options.mu), float(options.tau), float(bounds[0]), float(options.rho_max),
              float(options.relax), options.rho_rule == "spectral", np.int32(options.spectral_every),
              float(options.spectral_cor), float(options.spectral_step))
    k, X, U, _, v, rho, conv, oracle, r, K, p, d, hist, _ = jax.device_get(out)
    k = int(k)
    hist = np.asarray(hist)[:, :k]
    return SolveResult(
        method="admm", x=np.asarray(X), u=np.asarray(U), r=np.asarray(r), a=None, v=np.asarray(v), w=None,
        converged=bool(conv), iterations=k, oracle_calls=int(oracle), primal_residual=float(p),
        dual_residual=float(d), rho=float(rho), gains=ILQRGains(K=np.asarray(K)),
        wall_time_s=time.perf_counter() - start,
        history={"primal_residual": hist[0].tolist(), "dual_residual": hist[1].tolist(),
                 "rho": hist[2].tolist(), "tracker_iterations": hist[3].astype(int).tolist(),
                 "stop_reason": "converged" if bool(conv) else "max_iters"},
    )


__all__ = ["eligible", "solve_fused"]
