"""The Python API behind ``lca-ros solve``: resolve a problem, solve it, summarise the answer.

``target`` is a built-in scenario name (``lca-ros scenarios``), a YAML file that changes one
(see :mod:`lca_ros.userproblem`), or ``module:function`` returning a :class:`Problem`
(optionally ``(Problem, ADMMOptions)``). ``overrides`` are the ``--set KEY=VALUE`` pairs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .core.admm import ADMMOptions, SolveResult, solve_admm, solve_ilqr
from .core.problem import Problem
from .core.rollout import rollout

METHODS = ("admm", "ilqr")
OPTION_KEYS = ("tol", "rho", "max_iters", "tracker_iters", "tracker_tol", "balance_rho", "mu", "tau", "rho_max", "stall_iters", "fused",
               "relax", "rho_rule", "spectral_every", "spectral_cor", "spectral_step", "variant")
BUILD_KEYS = ("horizon", "x0", "cost_form", "goal")


class InputError(ValueError):
    """Bad input from the user (unknown scenario or key, bad shapes, malformed file): exit 2."""


@dataclass(frozen=True)
class Spec:
    """A resolved problem: the problem, its ADMM options, the baseline's iteration limit."""

    name: str
    problem: Problem
    options: ADMMOptions
    baseline_iters: int = 200


def _split_overrides(overrides: dict) -> tuple[dict, dict, dict]:
    opts = {k: v for k, v in overrides.items() if k in OPTION_KEYS}
    build = {k: v for k, v in overrides.items() if k in BUILD_KEYS}
    params = {k: v for k, v in overrides.items() if k not in OPTION_KEYS and k not in BUILD_KEYS}
    return opts, build, params


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else repr(v) if not isinstance(v, int) or isinstance(v, bool) else str(v)


def check_build(build: dict, n: int | None = None) -> dict:
    """``build`` (the ``horizon``/``x0``/``goal`` overrides) checked: the horizon an integer >= 1,
    ``x0``/``goal`` finite numbers (``x0`` of ``n`` entries when given); InputError naming the key."""
    out = dict(build)
    if out.get("horizon") is not None:
        h = out["horizon"]
        ok = isinstance(h, (int, float, np.integer, np.floating)) and not isinstance(h, bool)
        if not (ok and np.isfinite(h) and float(h) == int(h) and int(h) >= 1):
            raise InputError(f"horizon must be an integer >= 1, got {_show(h)}")
        out["horizon"] = int(h)
    for key in ("x0", "goal"):
        if out.get(key) is None:
            continue
        v = out[key]
        try:
            if isinstance(v, (str, bytes, dict, bool)):
                raise ValueError
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{key} must be a list of numbers, got {v!r}") from None
        if not np.all(np.isfinite(a)):
            raise InputError(f"{key} must be finite numbers, got {a.tolist()}")
        if key == "x0" and n is not None and a.shape != (n,):
            raise InputError(f"x0 has shape {a.shape}, expected ({n},): the state is {n}-D")
        out[key] = a
    return out


def _options(base: ADMMOptions, opts: dict) -> ADMMOptions:
    try:
        return dataclasses.replace(base, **opts)
    except (TypeError, ValueError) as e:
        raise InputError(str(e)) from None


def resolve(target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None) -> Spec:
    """The :class:`Spec` for ``target`` with initial state ``ic`` of ``seed`` and ``overrides``."""
    from . import scenarios

    overrides = dict(overrides or {})
    opts, build, params = _split_overrides(overrides)
    try:
        if target.endswith((".yaml", ".yml")):
            from .userproblem import load_yaml

            return load_yaml(target, ic=ic, seed=seed, overrides=overrides)
        if ":" in target and target.split(":", 1)[0] not in scenarios.SCENARIOS:
            from .userproblem import load_python

            return load_python(target, overrides=overrides)
        sc = scenarios.get(target)
        build = check_build(build)
        if "x0" not in build:
            build["x0"] = scenarios.initial_state(target, ic, seed)
        problem = sc.build(**build, **params)
        return Spec(target, problem, _options(sc.options, opts), sc.baseline_iters)
    except InputError:
        raise
    except (ValueError, TypeError, KeyError) as e:
        raise InputError(str(e).strip("'\"")) from None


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
    from .core.batch import sequential_reason as reason

    return reason(spec.problem, spec.options, method)


def solve_batch(spec: Spec, x0s, method: str = "admm", note=None) -> list[SolveResult]:
    """Solve ``spec`` from each start of ``x0s: [B, n]`` (everything else shared): one
    :class:`SolveResult` per start, equal to :func:`solve` of ``with_x0(spec, x0)``.

    ADMM where the fused loop applies and the iLQR baseline run all starts in one compiled
    call (:mod:`lca_ros.core.batch`); other problems (linear2d's LQR tracker, obstacles) are
    solved one by one, said once through ``note(message)`` (default: a ``UserWarning``).
    Summarise start ``i`` with ``summary(with_x0(spec, x0s[i]), results[i])``.
    """
    from .core import batch

    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; expected one of {list(METHODS)}")
    try:
        x0s = batch.check_starts(spec.problem, x0s)
    except ValueError as e:
        raise InputError(str(e)) from None
    if method == "ilqr":
        return batch.solve_ilqr_batch(spec.problem, x0s, max_iters=spec.baseline_iters)
    if note is None:
        import warnings

        note = lambda msg: warnings.warn(msg, stacklevel=3)  # noqa: E731
    return batch.solve_admm_batch(spec.problem, spec.options, x0s, note=note)


def executed_terminal_error(problem: Problem, u: np.ndarray) -> float:
    """Terminal error of the executed (noise-free, model) rollout of the returned inputs."""
    x = rollout(problem.dynamics, problem.x0, u)
    return problem.terminal_error(x[-1])


def summary(spec: Spec, result: SolveResult) -> dict:
    """The JSON object of ``lca-ros solve --json`` (see the README for the definitions)."""
    p = spec.problem
    err = executed_terminal_error(p, result.u)
    viol = p.constraint_violation(result.r, result.a)
    out = {
        "scenario": spec.name,
        "method": result.method,
        "converged": bool(result.converged),
        "stop_reason": result.history.get("stop_reason", "converged" if result.converged else "max_iters"),
        "admm_iterations": int(result.iterations) if result.method == "admm" else 0,
        "oracle_calls": int(result.oracle_calls),
        "primal_residual": float(result.primal_residual),
        "dual_residual": float(result.dual_residual),
        "rho": float(result.rho),
        "cost": p.cost(result.x, result.u),
        "terminal_error": err,
        "success": bool(err <= p.success_radius),
        "constraint_violation": {k: float(v) for k, v in viol.items()},
        "wall_time_s": float(result.wall_time_s),
        "x0": np.asarray(p.x0).tolist(),
        "x": np.asarray(result.x).tolist(),
        "u": np.asarray(result.u).tolist(),
        "r": np.asarray(result.r).tolist(),
    }
    if result.a is not None:
        out["a"] = np.asarray(result.a).tolist()
    return out
