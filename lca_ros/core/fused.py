"""The fused fast path: the whole ADMM loop of :mod:`.admm` as one ``jax.jit``.

When the r-update has a closed form and the tracker is iLQR, all three layers are pure array
code, so the loop runs inside one ``lax.while_loop``: the same planner (eq. 6a), the same
:func:`~.tracker.ilqr.ilqr_solve` (eq. 6b), the same over-relaxation, dual update and rho rule
(residual balancing or spectral, eq. 6c), with no Python between iterations. The closed forms
covered:

- no constraint set: :func:`~.planner.closed_form_r`;
- axis-aligned state bounds with diagonal ``Q_t`` (the corridors): the same closed form
  clipped to the per-step bounds, exact (as :class:`~.planner.Planner` does without a solver);
- an input box (``a = u``, eq. 22): ``a = clip(u + w)``, the exact projection, with the dual
  ``w`` and the ``a``-terms of the residuals, of the relaxation (``h_a``), of the spectral
  rule and of the tracker's cost.

With constraint sets the stall rule of :mod:`.dual` runs inside the loop as in the layered one.
Obstacles (the cvxpy QP) and the exact LQR tracker (linear2d) stay layered.

It is compiled once per (dynamics, C, n, m, N, history capacity, input reference or not);
``x0``, the costs, the bounds, ``rho``, ``tol``, ``max_iters``, ``tracker_iters``, ``relax``
and the rho rule are traced, so a new initial state never recompiles. :func:`solve_fused_batch`
runs the same loop under ``jax.vmap`` over initial states; the loop body is masked (a no-op for
a start that has stopped), so each start's iterates are those of its single solve. The layered
path stays the reference (the node graph runs it); the tests hold the two to 1e-6.
"""

from __future__ import annotations

import time
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .dual import STALL_FACTOR, balanced_rho, dual_residual, primal_residual, relaxed, spectral_rho
from .planner import _step_boxes, closed_form_r
from .options import stall_iters
from .problem import Problem
from .result import SolveResult, initial_guess
from .tracker.ilqr import ilqr_solve

NO_STALL = 2**30
"""``stall_iters`` passed to the loop where the stall rule is off (no constraint set)."""


def planner_bounds(problem: Problem):
    """``(lo, hi)``, each ``[N, q]`` for steps ``1..N``, of the clipped closed-form r-update
    (``+-inf`` where unbounded), or None where the r-update needs a solver: obstacles, a
    constraint row that is not an axis bound, a non-diagonal ``Q_t``, or crossing bounds (the
    layered planner then names the infeasible sets)."""
    N, q = problem.N, problem.q
    if problem.obstacles:
        return None
    cons = [(c, tuple(sorted(s for s in set(c.steps) if s >= 1))) for c in problem.state_constraints]
    cons = [(c, s) for c, s in cons if s]
    if not cons:
        return np.full((N, q), -np.inf), np.full((N, q), np.inf)
    box = _step_boxes(cons, np.asarray(problem.Q, dtype=float), N=N, q=q)
    if box is None or not np.all(box[0] <= box[1]):
        return None
    return box


def eligible(problem: Problem) -> bool:
    """A closed-form (or clipped closed-form) planner and an iLQR tracker (a nonlinear or
    low-order problem)."""
    return planner_bounds(problem) is not None and not (problem.is_linear and problem.full_order)


def _capacity(max_iters: int) -> int:
    """History arrays are sized to the next power of two, so most max_iters share a compile."""
    return max(64, 1 << (int(max_iters) - 1).bit_length())


@lru_cache(maxsize=32)
def _loop(dynamics, C_bytes: bytes, q: int, n: int, m: int, N: int, cap: int, use_a: bool):
    """The un-jitted loops: ``run(x0, *shared) -> final state`` (one start) and
    ``run_batch(x0s, state, floor, *shared)`` (starts ``x0s [B, n]``, from ``state``, or from the
    initial states if it is None, until at most ``floor`` starts are still running)."""
    C = np.frombuffer(C_bytes, dtype=float).reshape(q, n)
    Cj = jnp.asarray(C)

    def lane(x0, U0, V0, W0, Q, g, R, u_ref, r_lo, r_hi, a_lo, a_hi, rho0, tol, max_iters, tracker_iters,
             tracker_tol, balance, mu, tau, rho_lo, rho_hi, stall_iters,
             relax, spectral, spectral_every, spectral_cor, spectral_step):
        """One start's loop: ``(init, cond, masked_body)``."""
        from .tracker.ilqr import rollout

        X0 = rollout(dynamics, x0, U0)
        r0 = Cj @ x0
        W_unit = jnp.broadcast_to(0.5 * jnp.eye(q), (N + 1, q, q))
        c = jnp.broadcast_to(u_ref, (N, m))
        hist = jnp.full((4, cap), jnp.nan)
        # state: the loop's original 13 entries, then the input reference's a (= a_prev), w,
        # the stall rule's best primal residual, iterations since, stalled, and the spectral
        # rule's (r, a, lambda_hat_r, lambda_hat_a, C x, u, lambda_r, lambda_a) at its last
        # update (see .dual; flat, so the batch driver and the mask see arrays only; the a-parts
        # are unused without an input reference)
        CX0 = X0 @ Cj.T
        k0_state = (CX0, U0, rho0 * V0, rho0 * W0, CX0, U0, rho0 * V0, rho0 * W0)
        init = (jnp.int32(0), X0, U0, CX0, V0, rho0, jnp.asarray(False),
                jnp.int32(0), CX0, jnp.zeros((N, m, n)), jnp.asarray(0.0), jnp.asarray(0.0), hist,
                U0, W0, jnp.asarray(jnp.inf), jnp.int32(0), jnp.asarray(False)) + k0_state

        def cond(s):
            k, conv, stalled = s[0], s[CONV], s[STALLED]
            return (k < max_iters) & ~conv & ~stalled

        def input_reference(U, w, rho):
            """``a = clip(u + w)`` (the exact a-update) and the tracker's ``S``, ``c`` with it."""
            a = jnp.clip(U + w, a_lo, a_hi)
            S = R + 0.5 * rho * jnp.eye(m)
            c_a = jnp.linalg.solve(S, (R @ u_ref + 0.5 * rho * (a - w)).T).T
            return a, S, c_a

        def body(s):
            (k, X, U, r_prev, v, rho, _, oracle, _, _, _, _, hist, a_prev, w, best, since, _,
             rk0, ak0, lhk0, lhak0, cxk0, uk0, lk0, lwk0) = s
            CXk, Uk = X @ Cj.T, U
            r = closed_form_r(Q, g, CXk + v, rho, r0, xp=jnp)                            # (6a)
            r = jnp.concatenate([r[:1], jnp.clip(r[1:], r_lo, r_hi)])                      # axis bounds
            alpha = jnp.where(k == 0, 1.0, relax)                                          # relax_at
            h = relaxed(alpha, r, CXk)                                                     # over-relaxation
            if use_a:
                a = jnp.clip(Uk + w, a_lo, a_hi)                                           # (6a), a = u
                h_a = relaxed(alpha, a, Uk)
                S = R + 0.5 * rho * jnp.eye(m)
                c_u = jnp.linalg.solve(S, (R @ u_ref + 0.5 * rho * (h_a - w)).T).T
            else:
                a, S, c_u = None, R, c
            X, U, K, iters, _ = ilqr_solve(dynamics, C, x0, Uk, rho * W_unit, h - v, S, c_u,  # (6b)
                                           tracker_iters, tol=tracker_tol)
            CX = X @ Cj.T
            lam_hat = rho * (v + CXk - r)
            v = v + CX - h                                                                 # (6c)
            if use_a:
                lam_hat_a = rho * (w + Uk - a)
                w = w + U - h_a
            p = primal_residual(CX, r, U, a)
            d = dual_residual(rho, r, r_prev, a, a_prev if use_a else None)
            conv = (p <= tol) & (d <= tol)
            progress = p < STALL_FACTOR * best
            best, since = jnp.where(progress, p, best), jnp.where(progress, 0, since + 1)
            stalled = ~conv & (since >= stall_iters)
            spectral_now = spectral & ((k + 1) % spectral_every == 0)
            bal = balanced_rho(rho, p, d, mu, tau, xp=jnp)
            if use_a:
                parts = ((r - rk0, a - ak0), (lam_hat - lhk0, lam_hat_a - lhak0),
                         (cxk0 - CX, uk0 - U), (rho * v - lk0, rho * w - lwk0))
            else:
                parts = ((r - rk0,), (lam_hat - lhk0,), (cxk0 - CX,), (rho * v - lk0,))
            candidate = jnp.where(spectral, spectral_rho(rho, *parts, spectral_cor, bal, xp=jnp), bal)
            candidate = jnp.where(spectral, jnp.clip(candidate, rho / spectral_step, rho * spectral_step), candidate)
            apply = balance & ~conv & (~spectral | spectral_now)
            new_rho = jnp.where(apply, jnp.clip(candidate, rho_lo, rho_hi), rho)
            new_k0 = (r, a if use_a else ak0, lam_hat, lam_hat_a if use_a else lhak0,
                      CX, U if use_a else uk0, rho * v, rho * w if use_a else lwk0)
            k0_state = tuple(jnp.where(apply & spectral, new, old)
                             for new, old in zip(new_k0, (rk0, ak0, lhk0, lhak0, cxk0, uk0, lk0, lwk0)))
            v = v * (rho / new_rho)
            w = w * (rho / new_rho)
            hist = hist.at[:, k].set(jnp.stack([p, d, rho, iters.astype(float)]))
            return (k + 1, X, U, r, v, new_rho, conv, oracle + 1 + iters, r, K, p, d, hist,
                    a if use_a else a_prev, w, best, since, stalled) + k0_state

        def masked_body(s):
            """``body`` for a start still running, the identity for one that stopped: in a batch
            the loop runs until every start stops, and each keeps its own answer. (The history
            is left out: a stopped start writes only column ``k``, past its own history.)"""
            live = cond(s)
            return tuple(new if i == HIST else jnp.where(live, new, old) for i, (new, old) in enumerate(zip(body(s), s)))

        return init, cond, masked_body

    def run(x0, *shared):
        init, cond, step = lane(x0, *shared)
        return lax.while_loop(cond, step, init)

    def run_batch(x0s, state, floor, *shared):
        lanes = lambda f: jax.vmap(lambda x0, s: lane(x0, *shared)[f](s))  # noqa: E731
        if state is None:
            state = jax.vmap(lambda x0: lane(x0, *shared)[0])(x0s)
        return lax.while_loop(lambda S: jnp.sum(lanes(1)(x0s, S)) > floor, lambda S: lanes(2)(x0s, S), state)

    return run, run_batch


# indices into the loop's state tuple (``init`` in :func:`_loop`) and into its shared arguments
# (``_setup``), for the batch driver and the mask: keep them in step with ``init`` / ``_setup``
# (the spectral rule's k0 state, 8 entries, follows STALLED: STATE_END = STALLED + 1)
CONV, HIST, STALLED = 6, 12, 17
STATE_END = 18
MAX_ITERS_ARG = 13


@lru_cache(maxsize=32)
def _compiled(key):
    return jax.jit(_loop(*key)[0])


@lru_cache(maxsize=32)
def _compiled_batch(key):
    """``(start, resume)``: the batched loop from the initial states, and from a given state."""
    run_batch = _loop(*key)[1]
    return (jax.jit(lambda x0s, floor, *shared: run_batch(x0s, None, floor, *shared)), jax.jit(run_batch))


def _next_stage(n: int) -> int:
    """Compaction: a batch of ``n`` starts runs until at most this many still run (the largest
    power of two <= n / 4; 0, i.e. to the end, below 4), which then continue as a batch of that
    size. The sizes are fixed by ``n`` (1000, 128, 32, 8, 2), so each compiles once."""
    return 0 if n < 4 else 1 << ((n // 4).bit_length() - 1)


def _stages(n: int) -> list[int]:
    out = [n]
    while _next_stage(out[-1]):
        out.append(_next_stage(out[-1]))
    return out


def _run_batch(key, x0s, args):
    """The batched loop with compaction: when a quarter of the starts are still running, they
    continue in a smaller batch (padded with stopped starts, which the mask keeps unchanged), so
    a few slow starts do not keep the whole batch's arithmetic running. The same iterates per
    start as one batch to the end (only the batch size of the arithmetic changes)."""
    start, resume = _compiled_batch(key)
    n = len(x0s)
    floor = _next_stage(n)
    state = [np.array(a) for a in jax.device_get(start(x0s, np.int32(floor), *args))]
    max_iters = int(args[MAX_ITERS_ARG])
    while floor:
        live = np.flatnonzero((state[0] < max_iters) & ~state[CONV] & ~state[STALLED])
        if len(live) == 0:
            break
        size, floor = floor, _next_stage(floor)
        dead = np.flatnonzero(~np.isin(np.arange(n), live))[0]
        idx = np.concatenate([live, np.full(size - len(live), dead)])
        out = jax.device_get(resume(x0s[idx], tuple(a[idx] for a in state), np.int32(floor), *args))
        for a, o in zip(state, out):
            a[live] = np.asarray(o)[:len(live)]
    return state


def _setup(problem: Problem, options, u_init=None, dual_start=None):
    """The compile key and the loop's arguments after ``x0``."""
    from .dual import DualLayer

    if not eligible(problem):
        raise ValueError(f"{problem.name}: the fused path needs a closed-form planner and an iLQR tracker")
    _, U0 = initial_guess(problem, u_init)
    use_a = problem.has_input_reference
    C = np.ascontiguousarray(problem.C, dtype=float)
    key = (problem.dynamics, C.tobytes(), problem.q, problem.n, problem.m, problem.N,
           _capacity(options.max_iters), bool(use_a))
    lo, hi = planner_bounds(problem)
    box = problem.input_box
    a_lo = np.full(problem.m, -np.inf) if box is None else np.asarray(box.lower, float)
    a_hi = np.full(problem.m, np.inf) if box is None else np.asarray(box.upper, float)
    bounds = DualLayer.DEFAULT_RHO_BOUNDS
    V0 = np.zeros((problem.N + 1, problem.q)) if dual_start is None else np.asarray(dual_start.v, float)
    W0 = (np.zeros_like(U0) if dual_start is None or dual_start.w is None or not use_a
          else np.asarray(dual_start.w, float))
    rho0 = float(options.rho) if dual_start is None else float(dual_start.rho)
    stall = stall_iters(problem, options)
    args = (U0, V0, W0, np.asarray(problem.Q, float), np.asarray(problem.goal_ref, float),
            np.asarray(problem.R, float), np.asarray(problem.u_ref, float), lo, hi, a_lo, a_hi, rho0,
            float(options.tol), np.int32(options.max_iters), np.int32(options.tracker_iters),
            float(options.tracker_tol), bool(options.balance_rho), float(options.mu), float(options.tau),
            float(bounds[0]), float(options.rho_max), np.int32(NO_STALL if stall is None else stall),
            float(options.relax), options.rho_rule == "spectral", np.int32(options.spectral_every),
            float(options.spectral_cor), float(options.spectral_step))
    return key, args


def _result(problem: Problem, out, wall_time_s: float):
    from .tracker import ILQRGains

    k, X, U, _, v, rho, conv, oracle, r, K, p, d, hist, a, w, _, _, stalled = out[:STATE_END]
    k = int(k)
    hist = np.asarray(hist)[:, :k]
    use_a = problem.has_input_reference
    reason = "converged" if bool(conv) else ("stalled" if bool(stalled) else "max_iters")
    return SolveResult(
        method="admm", x=np.asarray(X), u=np.asarray(U), r=np.asarray(r), a=np.asarray(a) if use_a else None,
        v=np.asarray(v), w=np.asarray(w) if use_a else None,
        converged=bool(conv), iterations=k, oracle_calls=int(oracle), primal_residual=float(p),
        dual_residual=float(d), rho=float(rho), gains=ILQRGains(K=np.asarray(K)),
        wall_time_s=wall_time_s,
        history={"primal_residual": hist[0].tolist(), "dual_residual": hist[1].tolist(),
                 "rho": hist[2].tolist(), "tracker_iterations": hist[3].astype(int).tolist(),
                 "stop_reason": reason},
    )


def solve_fused(problem: Problem, options, u_init=None, dual_start=None):
    """Run the fused loop; returns the same :class:`~.admm.SolveResult` as ``solve_admm``."""
    start = time.perf_counter()
    key, args = _setup(problem, options, u_init, dual_start)
    out = jax.device_get(_compiled(key)(np.asarray(problem.x0, float), *args))
    return _result(problem, out, time.perf_counter() - start)


def solve_fused_batch(problem: Problem, options, x0s, u_init=None, dual_start=None) -> list:
    """The fused loop under ``vmap`` over the initial states ``x0s: [B, n]`` (everything else
    from ``problem``): one :class:`~.admm.SolveResult` per start, each equal to its single
    solve's; ``wall_time_s`` is the batch's wall time over ``B``. Compiled once per ``B``."""
    start = time.perf_counter()
    x0s = np.asarray(x0s, dtype=float)
    if x0s.ndim != 2 or x0s.shape[1] != problem.n or x0s.shape[0] < 1:
        raise ValueError(f"x0s has shape {x0s.shape}, expected (B, {problem.n}) with B >= 1")
    if x0s.shape[0] == 1:  # one start: the single solve
        res = solve_fused(problem.replace(x0=x0s[0]), options, u_init=u_init, dual_start=dual_start)
        return [res]
    key, args = _setup(problem, options, u_init, dual_start)
    out = _run_batch(key, x0s, args)
    wall = (time.perf_counter() - start) / x0s.shape[0]
    return [_result(problem, [o[i] for o in out], wall) for i in range(x0s.shape[0])]


def compile_batch(problem: Problem, options, batch_size: int) -> None:
    """Compile :func:`solve_fused_batch` for ``batch_size`` starts (running one iteration; the
    iteration limit is traced), so that a timed call that follows does not compile."""
    key, args = _setup(problem, options)
    args = list(args)
    args[MAX_ITERS_ARG] = np.int32(1)
    if int(batch_size) == 1:
        jax.block_until_ready(_compiled(key)(np.asarray(problem.x0, float), *args))
        return
    start, resume = _compiled_batch(key)
    for i, size in enumerate(_stages(int(batch_size))):
        # the calls _run_batch makes: the state comes back to the host as NumPy arrays (the
        # compile is keyed on them), then resumes at each later stage's size
        x0s = np.broadcast_to(np.asarray(problem.x0, float), (size, problem.n)).copy()
        state = tuple(np.array(a) for a in jax.device_get(start(x0s, np.int32(_next_stage(size)), *args)))
        if i:
            jax.block_until_ready(resume(x0s, state, np.int32(_next_stage(size)), *args))


__all__ = ["compile_batch", "eligible", "planner_bounds", "solve_fused", "solve_fused_batch"]
