"""The fused fast path: the whole ADMM loop of :mod:`.admm` as one ``jax.jit``.

When the r-update has a closed form and the tracker is iLQR, all three layers are pure array
code, so the loop runs inside one ``lax.while_loop``: the same planner (eq. 6a), the same
:func:`~.tracker.ilqr.ilqr_solve` (eq. 6b), the same dual step (:func:`~.dual.dual_step`: over-relaxation, dual
update, residuals, stall rule and rho rule, eq. 6c, on ``jax.numpy``), with no Python between
iterations. The loop's state is :class:`LoopState` and its arguments :class:`LoopArgs`, named. The closed forms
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
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .. import _jax  # noqa: F401  (float64 + the compile cache, before any tracing)
from .dual import DualSettings, DualState, continues, dual_step, oracle_count, planner_input, relaxed, tracker_costs
from .options import ADMMOptions, stall_iters
from .planner.closed_form import closed_form_bounds, closed_form_r
from .problem import Problem
from .result import DualStart, SolveResult, stop_reason
from .rollout import initial_guess
from .tracker import ILQRGains
from .tracker.ilqr import ilqr_solve
from .tracker.ilqr import rollout as traced_rollout

__all__ = ["LoopArgs", "LoopState", "compile_batch", "eligible", "planner_bounds", "solve_fused", "solve_fused_batch"]


def planner_bounds(problem: Problem):
    """The clipped closed form's bounds, or None where the r-update needs a solver: the planner's
    own rule, :func:`~.planner.closed_form.closed_form_bounds`."""
    return closed_form_bounds(problem)


def eligible(problem: Problem) -> bool:
    """A closed-form (or clipped closed-form) planner and an iLQR tracker (a nonlinear or
    low-order problem)."""
    return planner_bounds(problem) is not None and not (problem.is_linear and problem.full_order)


class LoopArgs(NamedTuple):
    """What every start of a solve shares (traced): the initial guess ``U0 [N, m]`` and duals
    ``V0 [N+1, q]``, ``W0 [N, m]`` (None without an input reference), the costs ``Q [N+1, q, q]``,
    ``g [N+1, q]``, ``R [m, m]``, ``u_ref [m]``, the planner's bounds ``r_lo, r_hi [N, q]``, the
    input box ``a_lo, a_hi [m]``, ``rho0``, the iteration limits, the dual step's settings, and the
    problem's cost on its free states ``Qx [N+1, n, n]``, ``x_ref [n]`` (None: none)."""

    U0: np.ndarray
    V0: np.ndarray
    W0: np.ndarray | None
    Q: np.ndarray
    g: np.ndarray
    R: np.ndarray
    u_ref: np.ndarray
    r_lo: np.ndarray
    r_hi: np.ndarray
    a_lo: np.ndarray
    a_hi: np.ndarray
    rho0: float
    max_iters: int
    tracker_iters: int
    tracker_tol: float
    dual: DualSettings
    Qx: np.ndarray | None = None
    x_ref: np.ndarray | None = None


class LoopState(NamedTuple):
    """The loop after ``dual.k`` iterations: the tracker's ``X [N+1, n]``, ``U [N, m]``, gains
    ``K [N, m, n]``, the oracle calls, the stop flags (``bad``: non-finite residuals), the history
    ``[4, cap]`` (primal and dual residual, rho, tracker iterations per iteration), the last
    residuals and the dual layer's state (whose ``r_prev``, ``a_prev`` are the last plan)."""

    X: jnp.ndarray
    U: jnp.ndarray
    K: jnp.ndarray
    oracle: jnp.ndarray
    conv: jnp.ndarray
    stalled: jnp.ndarray
    bad: jnp.ndarray
    hist: jnp.ndarray
    primal: jnp.ndarray
    dual_res: jnp.ndarray
    dual: DualState


class _Shape(NamedTuple):
    """What a compile is specialised to (with the history capacity ``cap``)."""

    dynamics: object
    C: np.ndarray
    N: int
    m: int
    cap: int
    use_a: bool


def _capacity(max_iters: int) -> int:
    """History arrays are sized to the next power of two, so most max_iters share a compile."""
    return max(64, 1 << (int(max_iters) - 1).bit_length())


def _init(sh: _Shape, x0, args: LoopArgs) -> LoopState:
    C = jnp.asarray(sh.C)
    X0 = traced_rollout(sh.dynamics, x0, args.U0)
    dual = DualState.initial(args.V0, args.W0 if sh.use_a else None, args.rho0, X0 @ C.T,
                             args.U0 if sh.use_a else None)
    dual = dual._replace(k=jnp.int32(0), best=jnp.asarray(jnp.inf), since=jnp.int32(0))
    f0 = jnp.asarray(0.0)
    no = jnp.asarray(False)
    return LoopState(X0, args.U0, jnp.zeros((sh.N, sh.m, sh.C.shape[1])), jnp.int32(0), no, no, no,
                     jnp.full((4, sh.cap), jnp.nan), f0, f0, dual)


def _running(args: LoopArgs, s: LoopState, xp=jnp):
    """:func:`~.dual.continues` after ``s.dual.k`` iterations (at 0: nothing stopped it yet)."""
    return continues(s.dual.k, args.max_iters, s.conv, s.stalled, s.bad, xp=xp)


def _body(sh: _Shape, x0, args: LoopArgs, s: LoopState) -> LoopState:
    """One ADMM iteration: (6a) the clipped closed form (and ``a = clip(u + w)``), (6b) iLQR
    toward the over-relaxed target, (6c) :func:`~.dual.dual_step`."""
    d = s.dual
    C = jnp.asarray(sh.C)
    y_r, y_a = planner_input(d.cx_prev, d.v, s.U, d.w if sh.use_a else None)
    r = closed_form_r(args.Q, args.g, y_r, d.rho, C @ x0, xp=jnp)                              # (6a)
    r = jnp.concatenate([r[:1], jnp.clip(r[1:], args.r_lo, args.r_hi)])                         # axis bounds
    a = jnp.clip(y_a, args.a_lo, args.a_hi) if sh.use_a else None                               # (6a), a = u
    alpha = jnp.where(d.k == 0, 1.0, args.dual.relax)                                           # relax_at
    h, h_a = relaxed(alpha, r, d.cx_prev), (relaxed(alpha, a, s.U) if sh.use_a else None)     # over-relaxation
    W, y, S, c = tracker_costs(d.rho, h, d.v, args.R, args.u_ref, sh.N, h_a, d.w if sh.use_a else None, xp=jnp)
    X, U, K, iters, _ = ilqr_solve(sh.dynamics, sh.C, x0, s.U, W, y, S, c, args.tracker_iters,          # (6b)
                                   tol=args.tracker_tol, P=args.Qx, z=args.x_ref)
    dual, out = dual_step(d, X @ C.T, r, U if sh.use_a else None, a, args.dual, xp=jnp)         # (6c)
    hist = s.hist.at[:, d.k].set(jnp.stack([out.primal_residual, out.dual_residual, d.rho, iters.astype(float)]))
    return LoopState(X, U, K, oracle_count(s.oracle, iters), out.converged, out.stalled, out.non_finite, hist,
                     out.primal_residual, out.dual_residual, dual)


def _masked_body(sh: _Shape, x0, args: LoopArgs, s: LoopState) -> LoopState:
    """``_body`` for a start still running, the identity for one that stopped: in a batch the
    loop runs until every start stops, and each keeps its own answer. (The history is left out: a
    stopped start writes only column ``k``, past its own history.)"""
    live = _running(args, s)
    new = _body(sh, x0, args, s)
    return jax.tree_util.tree_map(lambda n, o: jnp.where(live, n, o), new, s)._replace(hist=new.hist)


def _run(sh: _Shape, x0, args: LoopArgs) -> LoopState:
    return lax.while_loop(lambda s: _running(args, s), lambda s: _masked_body(sh, x0, args, s), _init(sh, x0, args))


def _run_batch(sh: _Shape, x0s, state, floor, args: LoopArgs) -> LoopState:
    """Starts ``x0s [B, n]`` from ``state`` (or from their initial states where it is None), until
    at most ``floor`` starts still run."""
    if state is None:
        state = jax.vmap(lambda x0: _init(sh, x0, args))(x0s)
    live = jax.vmap(lambda s: _running(args, s))
    step = jax.vmap(lambda x0, s: _masked_body(sh, x0, args, s))
    return lax.while_loop(lambda S: jnp.sum(live(S)) > floor, lambda S: step(x0s, S), state)


@lru_cache(maxsize=32)
def _shape(key) -> _Shape:
    dynamics, C_bytes, q, n, m, N, cap, use_a = key
    return _Shape(dynamics, np.frombuffer(C_bytes, dtype=float).reshape(q, n), N, m, cap, use_a)


@lru_cache(maxsize=32)
def _compiled(key):
    sh = _shape(key)
    return jax.jit(lambda x0, args: _run(sh, x0, args))


@lru_cache(maxsize=32)
def _compiled_batch(key):
    """``(start, resume)``: the batched loop from the initial states, and from a given state."""
    sh = _shape(key)
    return (jax.jit(lambda x0s, floor, args: _run_batch(sh, x0s, None, floor, args)),
            jax.jit(lambda x0s, state, floor, args: _run_batch(sh, x0s, state, floor, args)))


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


def _run_compacted(key, x0s, args: LoopArgs):
    """The batched loop with compaction: when a quarter of the starts are still running, they
    continue in a smaller batch (padded with stopped starts, which the mask keeps unchanged), so
    a few slow starts do not keep the whole batch's arithmetic running. The same iterates per
    start as one batch to the end (only the batch size of the arithmetic changes)."""
    start, resume = _compiled_batch(key)
    n = len(x0s)
    floor = _next_stage(n)
    leaves, tree = jax.tree_util.tree_flatten(jax.device_get(start(x0s, np.int32(floor), args)))
    leaves = [np.array(a) for a in leaves]
    while floor:
        state = jax.tree_util.tree_unflatten(tree, leaves)
        live = np.flatnonzero(_running(args, state, xp=np))
        if len(live) == 0:
            break
        size, floor = floor, _next_stage(floor)
        dead = np.flatnonzero(~np.isin(np.arange(n), live))[0]
        idx = np.concatenate([live, np.full(size - len(live), dead)])
        sub = jax.tree_util.tree_unflatten(tree, [a[idx] for a in leaves])
        out = jax.tree_util.tree_leaves(jax.device_get(resume(x0s[idx], sub, np.int32(floor), args)))
        for a, o in zip(leaves, out):
            a[live] = np.asarray(o)[:len(live)]
    return jax.tree_util.tree_unflatten(tree, leaves)


def _setup(problem: Problem, options: ADMMOptions, u_init=None, dual_start: DualStart | None = None):
    """The compile key and the loop's :class:`LoopArgs`."""
    if not eligible(problem):
        raise ValueError(f"{problem.name}: the fused path needs a closed-form planner and an iLQR tracker")
    _, U0 = initial_guess(problem, u_init)
    use_a = problem.has_input_reference
    C = np.ascontiguousarray(problem.C, dtype=float)
    key = (problem.dynamics, C.tobytes(), problem.q, problem.n, problem.m, problem.N,
           _capacity(options.max_iters), bool(use_a))
    lo, hi = planner_bounds(problem)
    box = problem.input_box
    m = problem.m
    V0 = np.zeros((problem.N + 1, problem.q)) if dual_start is None else np.asarray(dual_start.v, float)
    W0 = None if not use_a else (np.zeros_like(U0) if dual_start is None or dual_start.w is None
                                 else np.asarray(dual_start.w, float))
    cfg = DualSettings.of(options, stall_iters(problem, options))
    dual = DualSettings(*(np.asarray(v, dtype=np.int32 if isinstance(v, int) and not isinstance(v, bool) else None)
                          for v in cfg))
    args = LoopArgs(U0, V0, W0, np.asarray(problem.Q, float), np.asarray(problem.goal_ref, float),
                    np.asarray(problem.R, float), np.asarray(problem.u_ref, float), lo, hi,
                    np.full(m, -np.inf) if box is None else np.asarray(box.lower, float),
                    np.full(m, np.inf) if box is None else np.asarray(box.upper, float),
                    np.float64(options.rho if dual_start is None else dual_start.rho), np.int32(options.max_iters),
                    np.int32(options.tracker_iters), np.float64(options.tracker_tol), dual,
                    None if problem.Qx is None else np.asarray(problem.Qx, float),
                    None if problem.x_ref is None else np.asarray(problem.x_ref, float))
    return key, args


def _result(problem: Problem, out: LoopState, wall_time_s: float) -> SolveResult:
    d = out.dual
    k = int(d.k)
    hist = np.asarray(out.hist)[:, :k]
    use_a = problem.has_input_reference
    reason = stop_reason(bool(out.conv), bool(out.stalled), bool(out.bad))
    return SolveResult(
        method="admm", x=np.asarray(out.X), u=np.asarray(out.U), r=np.asarray(d.r_prev),
        a=np.asarray(d.a_prev) if use_a else None, v=np.asarray(d.v), w=np.asarray(d.w) if use_a else None,
        converged=bool(out.conv), iterations=k, oracle_calls=int(out.oracle), primal_residual=float(out.primal),
        dual_residual=float(out.dual_res), rho=float(d.rho), gains=ILQRGains(K=np.asarray(out.K)),
        wall_time_s=wall_time_s,
        history={"primal_residual": hist[0].tolist(), "dual_residual": hist[1].tolist(),
                 "rho": hist[2].tolist(), "tracker_iterations": hist[3].astype(int).tolist(),
                 "stop_reason": reason},
    )


def solve_fused(problem: Problem, options: ADMMOptions, u_init=None, dual_start: DualStart | None = None):
    """Run the fused loop; returns the same :class:`~.result.SolveResult` as ``solve_admm``."""
    start = time.perf_counter()
    key, args = _setup(problem, options, u_init, dual_start)
    out = jax.device_get(_compiled(key)(np.asarray(problem.x0, float), args))
    return _result(problem, out, time.perf_counter() - start)


def solve_fused_batch(problem: Problem, options: ADMMOptions, x0s, u_init=None, dual_start=None) -> list:
    """The fused loop under ``vmap`` over the initial states ``x0s: [B, n]`` (everything else
    from ``problem``): one :class:`~.result.SolveResult` per start, each equal to its single
    solve's; ``wall_time_s`` is the batch's wall time over ``B``. Compiled once per ``B``."""
    start = time.perf_counter()
    x0s = np.asarray(x0s, dtype=float)
    if x0s.ndim != 2 or x0s.shape[1] != problem.n or x0s.shape[0] < 1:
        raise ValueError(f"x0s has shape {x0s.shape}, expected (B, {problem.n}) with B >= 1")
    if x0s.shape[0] == 1:  # one start: the single solve
        return [solve_fused(problem.replace(x0=x0s[0]), options, u_init=u_init, dual_start=dual_start)]
    key, args = _setup(problem, options, u_init, dual_start)
    out = _run_compacted(key, x0s, args)
    wall = (time.perf_counter() - start) / x0s.shape[0]
    return [_result(problem, jax.tree_util.tree_map(lambda a, i=i: a[i], out), wall) for i in range(x0s.shape[0])]


def compile_batch(problem: Problem, options: ADMMOptions, batch_size: int) -> None:
    """Compile :func:`solve_fused_batch` for ``batch_size`` starts (running one iteration; the
    iteration limit is traced), so that a timed call that follows does not compile."""
    key, args = _setup(problem, options)
    args = args._replace(max_iters=np.int32(1))
    if int(batch_size) == 1:
        jax.block_until_ready(_compiled(key)(np.asarray(problem.x0, float), args))
        return
    start, resume = _compiled_batch(key)
    for i, size in enumerate(_stages(int(batch_size))):
        # the calls _run_compacted makes: the state comes back to the host as NumPy arrays (the
        # compile is keyed on them), then resumes at each later stage's size
        x0s = np.broadcast_to(np.asarray(problem.x0, float), (size, problem.n)).copy()
        state = jax.tree_util.tree_map(np.array, jax.device_get(start(x0s, np.int32(_next_stage(size)), args)))
        if i:
            jax.block_until_ready(resume(x0s, state, np.int32(_next_stage(size)), args))
