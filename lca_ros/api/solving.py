"""Solve a resolved problem (one start or a batch of starts) and summarise the answer."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np

from ..core import batch
from ..core.admm import SolveResult, solve_admm, solve_ilqr
from ..core.batch import sequential_reason as reason
from ..core.mpc import PlantLoop
from ..core.problem import Problem
from ..core.rollout import rollout
from ..scenarios import plant_settings
from .spec import METHODS, InputError, Spec

__all__ = ["closed_loop", "executed_terminal_error", "non_finite", "sequential_reason", "solve", "solve_batch",
           "summary", "with_x0"]


def solve(spec: Spec, method: str = "admm", **kwargs) -> SolveResult:
    """Solve a resolved problem with ADMM (the layered controller) or the iLQR baseline."""
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; expected one of {list(METHODS)}")
    if method == "ilqr":
        return solve_ilqr(spec.problem, max_iters=spec.baseline_iters, **kwargs)
    return solve_admm(spec.problem, spec.options, **kwargs)


def with_x0(spec: Spec, x0) -> Spec:
    """``spec`` started from ``x0`` instead (what ``resolve`` gives for that initial state)."""
    return dataclasses.replace(spec, problem=spec.problem.replace(x0=np.asarray(x0, dtype=float)))


def sequential_reason(spec: Spec, method: str = "admm") -> str | None:
    """None when :func:`solve_batch` runs ``spec``'s starts in one batched call; else why not."""

    return reason(spec.problem, spec.options, method)


def solve_batch(spec: Spec, x0s, method: str = "admm", note=None) -> list[SolveResult]:
    """Solve ``spec`` from each start of ``x0s: [B, n]`` (everything else shared): one
    :class:`SolveResult` per start, equal to :func:`solve` of ``with_x0(spec, x0)``.

    ADMM where the fused loop applies and the iLQR baseline run all starts in one compiled
    call (:mod:`lca_ros.core.batch`); other problems (linear2d's LQR tracker, obstacles) are
    solved one by one, said once through ``note(message)`` (default: a ``UserWarning``).
    Summarise start ``i`` with ``summary(with_x0(spec, x0s[i]), results[i])``.
    """

    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; expected one of {list(METHODS)}")
    try:
        x0s = batch.check_starts(spec.problem, x0s)
    except ValueError as e:
        raise InputError(str(e)) from None
    if method == "ilqr":
        return batch.solve_ilqr_batch(spec.problem, x0s, max_iters=spec.baseline_iters)
    if note is None:
        note = lambda msg: warnings.warn(msg, stacklevel=3)  # noqa: E731
    return batch.solve_admm_batch(spec.problem, spec.options, x0s, note=note)


def executed_terminal_error(problem: Problem, u: np.ndarray) -> float:
    """Terminal error of the executed (noise-free, model) rollout of the returned inputs."""
    x = rollout(problem.dynamics, problem.x0, u)
    return problem.terminal_error(x[-1])


def non_finite(problem: Problem, result: SolveResult) -> dict | None:
    """Where a solve's answer stopped being a number: ``{"where": "solve", "iteration"}`` when its
    iterates did, ``{"where": "executed rollout", "step", "last_finite_state"}`` when the rollout
    of its inputs did; None when neither."""
    if result.history.get("stop_reason") == "non_finite" or not (np.all(np.isfinite(result.x))
                                                                  and np.all(np.isfinite(result.u))):
        return {"where": "solve", "iteration": int(result.iterations)}
    x = rollout(problem.dynamics, problem.x0, result.u)
    bad = np.flatnonzero(~np.all(np.isfinite(x), axis=1))
    if bad.size:
        return {"where": "executed rollout", "step": int(bad[0]), "last_finite_state": x[bad[0] - 1].tolist()}
    return None


def closed_loop(spec: Spec, result: SolveResult, plant: dict | None = None) -> dict:
    """The plant's one-shot closed loop of ``result`` in process: what the graph's plant runs on the
    same solution with the same settings (``plant``: over ``sim/plant.yaml``), its summary."""
    loop = PlantLoop(spec.problem, plant_settings(plant))
    loop.ask()
    loop.adopt(result.x, result.u, result.gains, result.r)
    while (step := loop.tick()) is not None and not step.done:
        pass
    return loop.summary()


def _measured(v) -> float | None:
    """A quantity of the solve, or None where its method has none (the iLQR baseline's residuals, rho)."""
    return None if v is None else float(v)


def summary(spec: Spec, result: SolveResult) -> dict:
    """The JSON object of ``lca-ros solve --json`` (see docs/usage.md for the definitions): the
    solver's own ``stop_reason``; ``admm_iterations``, ``primal_residual``, ``dual_residual`` and
    ``rho`` None (JSON null) for the iLQR baseline, which has none of them."""
    p = spec.problem
    err = executed_terminal_error(p, result.u)
    viol = p.constraint_violation(result.r, result.a)
    out = {
        "scenario": spec.name,
        "method": result.method,
        "converged": bool(result.converged),
        "stop_reason": result.history["stop_reason"],
        "admm_iterations": int(result.iterations) if result.method == "admm" else None,
        "oracle_calls": int(result.oracle_calls),
        "primal_residual": _measured(result.primal_residual),
        "dual_residual": _measured(result.dual_residual),
        "rho": _measured(result.rho),
        "cost": p.cost(result.x, result.u),
        "terminal_error": err,
        "success": bool(err <= p.success_radius),
        "constraint_violation": {k: float(v) for k, v in viol.items()},
        "wall_time_s": float(result.wall_time_s),
        "x0": np.asarray(p.x0).tolist(),
        "x": np.asarray(result.x).tolist(),
        "u": np.asarray(result.u).tolist(),
        "r": np.asarray(result.r).tolist(),
        "non_finite": non_finite(p, result),
    }
    if result.a is not None:
        out["a"] = np.asarray(result.a).tolist()
    return out
