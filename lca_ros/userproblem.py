"""Users' own problems: a YAML file that changes a built-in scenario, or a Python factory.

YAML (every key but ``scenario`` optional)::

    scenario: unicycle            # the built-in scenario to start from (lca-ros scenarios)
    horizon: 30
    x0: [0.0, 0.0, 0.0]           # omitted: drawn by --ic / --seed from the scenario's distribution
    goal: [4.0, 1.0]              # the goal state (or its leading coordinates)
    cost_form: goal               # or "authors"
    params: {}                    # system parameters, e.g. {force_limit: 10} for cartpole
    options: {rho: 25, tol: 0.01, max_iters: 500, tracker_iters: 2}
    constraints:
      bounds:                     # per-axis bounds on the reference r_t at steps [first, last]
        - {name: lane, axis: 1, lower: -0.5, upper: 2.5, steps: [1, 30]}
      obstacles:                  # rectangles on reference axes (0, 1)
        - {lower: [1.0, 0.5], upper: [1.5, 1.0]}
      workspace: {lower: [-10, -10, -13], upper: [10, 10, 13]}
      input: {lower: [-7, null], upper: [7, null]}   # null = unbounded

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

from .core.admm import ADMMOptions
from .core.problem import AffineConstraint, InputBox, Problem, Rectangle

YAML_KEYS = {"scenario", "horizon", "x0", "goal", "cost_form", "params", "options", "constraints"}
CONSTRAINT_KEYS = {"bounds", "obstacles", "workspace", "input"}


def _first_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _err(path, msg):
    from .api import InputError

    return InputError(f"{path}: {msg}")


def _bounds(path, items, q: int, N: int) -> tuple[AffineConstraint, ...]:
    out = []
    for i, b in enumerate(items or []):
        if not isinstance(b, dict) or "axis" not in b:
            raise _err(path, f"constraints.bounds[{i}] needs at least 'axis' and one of 'lower'/'upper'")
        axis = int(b["axis"])
        if not 0 <= axis < q:
            raise _err(path, f"constraints.bounds[{i}].axis {axis} out of range for a {q}-D reference")
        first, last = (b.get("steps") or [1, N])
        e = np.eye(q)[axis]
        G, h = [], []
        if b.get("upper") is not None:
            G.append(e), h.append(float(b["upper"]))
        if b.get("lower") is not None:
            G.append(-e), h.append(-float(b["lower"]))
        if not G:
            raise _err(path, f"constraints.bounds[{i}] has neither 'lower' nor 'upper'")
        out.append(AffineConstraint(G=np.array(G), h=np.array(h), steps=tuple(range(int(first), int(last) + 1)),
                                    name=str(b.get("name", f"bound {i} on axis {axis}"))))
    return tuple(out)


def _input_box(path, spec, m: int) -> InputBox | None:
    if spec is None:
        return None
    lo = [(-np.inf if v is None else float(v)) for v in spec.get("lower", [None] * m)]
    hi = [(np.inf if v is None else float(v)) for v in spec.get("upper", [None] * m)]
    if len(lo) != m or len(hi) != m:
        raise _err(path, f"constraints.input needs {m} lower and {m} upper entries")
    return InputBox(lower=np.array(lo), upper=np.array(hi), name=str(spec.get("name", "input limit")))


def load_yaml(path: str, ic: int = 0, seed: int = 0, overrides: dict | None = None):
    """Resolve a YAML problem file into a :class:`~lca_ros.api.Spec` (``overrides`` win)."""
    import yaml

    from . import scenarios
    from .api import InputError, OPTION_KEYS, Spec, _options, _split_overrides, check_build

    p = Path(path)
    if not p.is_file():
        raise _err(path, "no such file")
    try:
        data = yaml.safe_load(p.read_text())
    except yaml.YAMLError as e:
        raise _err(path, f"malformed YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(data, dict) or "scenario" not in data:
        raise _err(path, "expected a mapping with at least 'scenario: NAME'")
    unknown = set(data) - YAML_KEYS
    if unknown:
        raise _err(path, f"unknown key(s) {sorted(unknown)}; allowed: {sorted(YAML_KEYS)}")
    name = str(data["scenario"])
    sc = scenarios.get(name)
    opts, build, params = _split_overrides(dict(overrides or {}))
    if not isinstance(data.get("options") or {}, dict):
        raise _err(path, f"options must be a mapping, got {data['options']!r}")
    if not isinstance(data.get("params") or {}, dict):
        raise _err(path, f"params must be a mapping, got {data['params']!r}")
    if not isinstance(data.get("constraints") or {}, dict):
        raise _err(path, f"constraints must be a mapping, got {data['constraints']!r}")
    file_opts = {k: _number(v) for k, v in (data.get("options") or {}).items()}
    bad = set(file_opts) - set(OPTION_KEYS)
    if bad:
        raise _err(path, f"unknown option(s) {sorted(bad)}; allowed: {list(OPTION_KEYS)}")
    try:
        kwargs = check_build({k: data[k] for k in ("horizon", "x0", "goal", "cost_form") if data.get(k) is not None})
    except InputError as e:
        raise _err(path, str(e)) from None
    kwargs.update(build)
    kwargs = check_build(kwargs)
    if "x0" not in kwargs:
        kwargs["x0"] = scenarios.initial_state(name, ic, seed)
    problem = sc.build(**kwargs, **{**(data.get("params") or {}), **params})
    try:
        problem = _constrained(path, problem, data.get("constraints") or {})
    except InputError:
        raise
    except (ValueError, TypeError, KeyError, IndexError, AttributeError) as e:
        raise _err(path, f"bad constraints: {type(e).__name__}: {_first_line(e)}") from None
    options = _options(_options(sc.options, file_opts), opts)
    return Spec(f"{p.name} ({name})", problem, options, sc.baseline_iters)


def _number(v):
    """A YAML 1.1 string such as ``1e-3`` as the float it means; anything else as it is."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            pass
    return v


def _constrained(path, problem, cons: dict):
    """``problem`` with the file's ``constraints`` added."""
    bad = set(cons) - CONSTRAINT_KEYS
    if bad:
        raise _err(path, f"unknown constraint kind(s) {sorted(bad)}; allowed: {sorted(CONSTRAINT_KEYS)}")
    changes = {}
    if cons.get("bounds"):
        changes["state_constraints"] = problem.state_constraints + _bounds(path, cons["bounds"], problem.q, problem.N)
    if cons.get("obstacles"):
        changes["obstacles"] = problem.obstacles + tuple(
            Rectangle(lower=tuple(o["lower"]), upper=tuple(o["upper"]), axes=tuple(o.get("axes", (0, 1))),
                      name=str(o.get("name", f"obstacle {i}")))
            for i, o in enumerate(cons["obstacles"]))
    if cons.get("workspace"):
        changes["workspace"] = (np.asarray(cons["workspace"]["lower"], float), np.asarray(cons["workspace"]["upper"], float))
    elif changes.get("obstacles") and problem.workspace is None:
        bound = np.full(problem.q, 10.0)
        changes["workspace"] = (-bound, bound)
    if cons.get("input"):
        changes["input_box"] = _input_box(path, cons["input"], problem.m)
    if changes:
        problem = problem.replace(**changes)
    return problem


def load_python(target: str, overrides: dict | None = None):
    """Resolve ``module:function`` into a :class:`~lca_ros.api.Spec`."""
    from .api import Spec, _options, _split_overrides, check_build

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
    opts, build, params = _split_overrides(dict(overrides or {}))
    if "x0" in build:
        problem = problem.replace(x0=check_build({"x0": build.pop("x0")}, problem.n)["x0"])
    if build or params:
        raise _err(target, f"only ADMM options and x0 can be --set on a Python problem, not {sorted({**build, **params})}")
    return Spec(target, problem, dataclasses.replace(_options(options, opts)), 200)
