"""Naming a problem: a built-in scenario, a YAML file that changes one, or a Python factory.

:func:`resolve` is the one entry: ``target`` is a scenario name (``lca-ros scenarios``), a YAML
file, or ``module:function``; ``overrides`` are the ``--set KEY=VALUE`` pairs.

YAML: the built-ins' own format (:mod:`lca_ros.scenarios.schema`; copy a file of ``sim/scenarios/``),
or ``scenario: NAME`` and what the file changes of that built-in, e.g.::
    scenario: unicycle-loworder   # the built-in scenario to start from (lca-ros scenarios)
    horizon: 30
    x0: [0.0, 0.0, 0.0]           # omitted: drawn by --ic / --seed from the scenario's distribution
    goal: [4.0, 1.0]              # the goal state (or its leading coordinates)
    options: {tol: 0.01, max_iters: 1000}
    constraints:                  # added to the built-in's
      bounds:
        - {name: lane, axis: 1, lower: -0.5, upper: 1.5, steps: [1, N]}
      input: {lower: [-5, null], upper: [5, null]}   # null = unbounded

Python: ``module:function`` (the module importable from the current directory) returning a
:class:`~lca_ros.core.problem.Problem`, or ``(Problem, ADMMOptions)``; ``--set`` keys of
:class:`~lca_ros.core.admm.ADMMOptions` apply to it.
"""

from __future__ import annotations

import dataclasses
import importlib
import sys
from pathlib import Path

import numpy as np

from .. import scenarios
from ..core.options import ADMMOptions
from ..core.problem import Problem
from ..scenarios.data import read_yaml
from .spec import OPTION_KEYS, InputError, Spec, check_build, merge_options, split_overrides

__all__ = ["check", "load_python", "load_yaml", "resolve"]


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _err(path, msg):
    return InputError(f"{path}: {msg}")


def resolve(target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None) -> Spec:
    """The :class:`Spec` for ``target`` with initial state ``ic`` of ``seed`` and ``overrides``."""
    return _resolve(target, ic, seed, overrides, make=True)


def check(target: str, overrides: dict | None = None) -> None:
    """What :func:`resolve` checks before it builds the problem, without JAX: a built-in's name, a YAML
    file's keys and values, the ``--set`` keys and values (InputError naming the first bad one). A
    ``module:function`` problem is checked where it is resolved (its module brings its own imports)."""
    _resolve(target, 0, 0, overrides, make=False)


def _resolve(target: str, ic: int, seed: int, overrides: dict | None, make: bool) -> Spec | None:
    overrides = dict(overrides or {})
    opts, keys, node, params = split_overrides(overrides)
    if node:
        raise InputError(f"{', '.join(sorted(node))}: node setting(s) of the graph (lca-ros launch / run), "
                         f"not of the problem")
    try:
        if target.endswith((".yaml", ".yml")):
            return _load_yaml(target, ic, seed, overrides, make)
        if ":" in target and target.split(":", 1)[0] not in scenarios.SCENARIOS:
            return load_python(target, overrides=overrides) if make else None
        sc = scenarios.get(target)
        options = merge_options(sc.options, opts)  # the values checked before the problem is built (JAX)
        keys = check_build(keys)
        if not make:
            return None
        if "x0" not in keys:
            keys["x0"] = scenarios.initial_state(target, ic, seed)
        problem = sc.build(**keys, **params)
        return Spec(target, problem, options, sc.baseline_iters)
    except InputError:
        raise
    except (ValueError, TypeError, KeyError) as e:
        raise InputError(str(e).strip("'\"")) from None


def load_yaml(path: str, ic: int = 0, seed: int = 0, overrides: dict | None = None) -> Spec:
    """Resolve a YAML problem file into a :class:`~lca_ros.api.Spec` (``overrides`` win).

    The file is in the built-ins' format (:mod:`lca_ros.scenarios.schema`): either a whole problem
    (``system: NAME``, e.g. a copy of ``sim/scenarios/unicycle.yaml``), or ``scenario: NAME`` and
    the keys it changes of that built-in (:func:`~lca_ros.scenarios.schema.over`)."""
    return _load_yaml(path, ic, seed, overrides, make=True)


def _load_yaml(path: str, ic: int, seed: int, overrides: dict | None, make: bool) -> Spec | None:
    """:func:`load_yaml`; with ``make`` false only its checks before the build (None)."""
    p = Path(path)
    if not p.is_file():
        raise _err(path, "no such file")
    try:
        data = read_yaml(p)
    except ValueError as e:
        raise InputError(str(e)) from None
    if not isinstance(data, dict) or not ("scenario" in data or "system" in data):
        raise _err(path, "expected a mapping with 'scenario: NAME' (a built-in to change) or 'system: NAME' "
                         "(a whole problem)")
    unknown = set(data) - scenarios.schema.KEYS
    if unknown:
        raise _err(path, f"unknown key(s) {sorted(unknown)}; allowed: {sorted(scenarios.schema.KEYS)}")
    for key in ("options", "params", "constraints", "costs", "success", "initial_state"):
        if not isinstance(data.get(key) or {}, dict):
            raise _err(path, f"{key} must be a mapping, got {data[key]!r}")
    file_opts = {k: _number(v) for k, v in (data.get("options") or {}).items()}
    bad = set(file_opts) - set(OPTION_KEYS)
    if bad:
        raise _err(path, f"unknown option(s) {sorted(bad)}; allowed: {list(OPTION_KEYS)}")
    try:
        kwargs = check_build({k: data[k] for k in ("horizon", "x0", "goal", "cost_form") if data.get(k) is not None})
    except InputError as e:
        raise _err(path, str(e)) from None
    opts, build, _, params = split_overrides(dict(overrides or {}))
    kwargs = check_build({**kwargs, **build})
    if "scenario" in data:
        base = scenarios.get(str(data["scenario"]))
        sc = scenarios.Scenario(base.name, base.summary, scenarios.schema.over(base.data, data))
        label, draw = f"{p.name} ({base.name})", lambda: scenarios.initial_state(base.name, ic, seed)
    else:
        sc = scenarios.Scenario(str(data.get("name", p.stem)), str(data.get("summary", "")), data)
        label = f"{p.name} ({sc.name})" if sc.name != p.stem else p.name
        draw = lambda: _draw(sc, ic, seed)  # noqa: E731
    file_base = {k: v for k, v in (sc.data.get("options") or {}).items() if k not in file_opts}
    options = merge_options(merge_options(ADMMOptions(**file_base), file_opts), opts)  # before the build (JAX)
    if not make:
        return None
    try:
        if "x0" not in kwargs:
            kwargs["x0"] = draw()
        problem = sc.build(**kwargs, **params)
    except InputError:
        raise
    except ValueError as e:
        raise _err(path, _first_line(e)) from None
    except (TypeError, KeyError, IndexError, AttributeError) as e:
        raise _err(path, f"bad problem data: {type(e).__name__}: {_first_line(e)}") from None
    return Spec(label, problem, options, sc.baseline_iters)


def _draw(sc, ic: int, seed: int):
    """Start ``ic`` of a file's own initial-state distribution (the built-ins' rule)."""
    if ic < 0:
        raise ValueError(f"--ic must be >= 0, got {ic}")
    rng = np.random.default_rng(seed)
    return [sc.sample_x0(rng) for _ in range(ic + 1)][ic]


def _number(v):
    """A YAML 1.1 string such as ``1e-3`` as the float it means; anything else as it is."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            pass
    return v


def load_python(target: str, overrides: dict | None = None):
    """Resolve ``module:function`` into a :class:`~lca_ros.api.Spec`."""
    module_name, _, func_name = target.partition(":")
    if "" not in sys.path and "." not in sys.path:
        sys.path.insert(0, "")
    try:
        func = getattr(importlib.import_module(module_name), func_name)
    except (ImportError, AttributeError) as e:
        raise _err(target, f"cannot load the problem factory: {e}") from None
    try:
        out = func()
    except Exception as e:  # noqa: BLE001 - the user's code: bad input, said in one line
        raise _err(target, f"the factory failed: {type(e).__name__}: {_first_line(e)}") from None
    problem, options = (out if isinstance(out, tuple) else (out, ADMMOptions()))
    if not isinstance(problem, Problem) or not isinstance(options, ADMMOptions):
        raise _err(target, "the factory must return a Problem or (Problem, ADMMOptions)")
    opts, build, _, params = split_overrides(dict(overrides or {}))
    if "x0" in build:
        problem = problem.replace(x0=check_build({"x0": build.pop("x0")}, problem.n)["x0"])
    if build or params:
        raise _err(target,
                   f"only ADMM options and x0 can be --set on a Python problem, not {sorted({**build, **params})}")
    return Spec(target, problem, dataclasses.replace(merge_options(options, opts)), 200)
