"""The one problem file format: a mapping (``sim/scenarios/*.yaml``, or a user's file) -> a Problem.

Keys (every built-in in ``sim/scenarios/`` uses them; a user's file may instead start from a
built-in with ``scenario: NAME`` and change any of them)::

    name, summary                 # what `lca-ros scenarios` lists
    system: unicycle              # the dynamics, by name (SYSTEMS: linear2d, cartpole, unicycle, quadrotor)
    integrator: euler             # euler | rk4: how the solvers discretise its vector field (not for linear2d)
    dt: 0.1                       # sampling time
    params: {force_limit: 100}    # system parameters over the system's defaults
    noise: 0.1                    # process noise H = 0.1 I (linear systems)
    horizon: 20                   # N
    goal: [3.0, 2.0, 0.0]         # the goal state (or its leading coordinates)
    track: circle                 # instead of a goal: the planner tracks a named signal s_t (SIGNALS)
    success: {indices: [0, 1], angles: [], radius: 0.5}   # ||wrap(x_N[indices] - goal[indices])|| <= radius
    reference: all | [0, 1]       # r = C x: the state coordinates the planner plans (all: C = I)
    costs: {stage: 0.1, terminal: 1000, input: 0.01}      # Q_t = stage I (t < N), Q_N = terminal I, R = input I
                                  # free: w -> a cost w |x_t - goal|^2 on the coordinates the reference leaves free
    cost_form: goal | authors     # authors: stage targets at the origin, only the terminal one at the goal
    input_reference: zero | hover # the input the cost is centred on (INPUT_REFERENCES)
    initial_state: {distribution: normal | uniform (low, high) | zeros}
    x0: [0, 0, 0]                 # a fixed start instead of the distribution
    options: {tol: 0.01}          # ADMM options (lca_ros.core.admm.ADMMOptions)
    mujoco_model: cartpole.xml    # the MJCF model of plant_integrator: mujoco (a name under sim/models/, or a path)
    baseline_iters: 200           # the iLQR baseline's iteration limit
    constraints:
      bounds:                     # lower <= r_t[axis] <= upper at steps first..last (N: the horizon,
        - {name: lane, axis: 1, lower: -0.5, upper: 1.5, steps: [1, N/2]}   # "/" rounds down)
      obstacles:                  # rectangles the plan must stay outside, on reference axes (0, 1)
        - {lower: [1.0, 0.5], upper: [1.5, 1.0]}
      workspace: {lower: [-10, -10, -13], upper: [10, 10, 13]}   # big-M bounds (default +-10 with obstacles)
      input: {lower: [-7, null], upper: [7, null]}                # a = u box, null = unbounded

Dynamics, signals and samplers stay code, referenced by name. Steps written with ``N`` follow
``--set horizon``. Errors are ``ValueError`` naming the key.
"""

from __future__ import annotations

import ast
import operator
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np

from ..core.problem import AffineConstraint, InputBox, Problem, Rectangle

__all__ = ["CONSTRAINT_KEYS", "COST_FORMS", "DEFAULT_WORKSPACE", "KEYS", "SAMPLERS", "SYSTEM_NAMES", "build",
           "dynamics_for", "over", "sample_x0", "step_index", "System", "system_of"]

KEYS = {"scenario", "name", "summary", "system", "integrator", "dt", "params", "noise", "horizon", "goal", "track",
        "success", "reference", "costs", "cost_form", "input_reference", "initial_state", "x0", "options",
        "baseline_iters", "constraints", "mujoco_model"}
CONSTRAINT_KEYS = {"bounds", "obstacles", "workspace", "input"}
COST_FORMS = ("goal", "authors")
DEFAULT_WORKSPACE = 10.0


@dataclass(frozen=True)
class System:
    """A system the files name: sizes, default parameters, and its vector field (or, for a
    discrete linear system, ``A``, ``B`` and the exact step)."""

    n: int
    m: int
    params: dict = field(default_factory=dict)
    ode: Callable | None = None
    A: np.ndarray | None = None
    B: np.ndarray | None = None
    step: Callable | None = None


#: the systems the files name, in the paper's order (the tables below, loaded on first use: the
#: systems are JAX code, imported when first evaluated, and the names are all a scenario's lookup needs)
SYSTEM_NAMES = ("linear2d", "cartpole", "unicycle", "quadrotor")


@lru_cache(maxsize=None)
def _tables() -> dict:
    """``SYSTEMS`` (name -> :class:`System`), ``SIGNALS`` (horizon -> s: [N+1, q]) and ``INPUT_REFERENCES``."""
    from ..systems import cartpole, linear2d, quadrotor, unicycle  # noqa: PLC0415  (the system modules: only to build or draw)

    systems = {
        "linear2d": System(2, 2, A=linear2d.A, B=linear2d.B, step=linear2d.step),
        "cartpole": System(4, 1, dict(cartpole.PARAMS), ode=cartpole.ode),
        "unicycle": System(3, 2, dict(unicycle.PARAMS), ode=unicycle.ode),
        "quadrotor": System(12, 4, dict(quadrotor.PARAMS), ode=quadrotor.ode),
    }
    return {"SYSTEMS": systems, "SIGNALS": {"circle": linear2d.reference_signal},
            "INPUT_REFERENCES": {"zero": lambda system, params: np.zeros(system.m),
                                 "hover": lambda system, params: quadrotor.hover_input(params)}}


def __getattr__(name: str):
    """``SYSTEMS``, ``SIGNALS``, ``INPUT_REFERENCES`` (:func:`_tables`; not in ``__all__``: loaded on use)."""
    if name in ("SYSTEMS", "SIGNALS", "INPUT_REFERENCES"):
        return _tables()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


SAMPLERS = {
    "normal": lambda rng, n, spec: rng.standard_normal(n),
    "uniform": lambda rng, n, spec: rng.uniform(float(spec.get("low", 0.0)), float(spec.get("high", 1.0)), n),
    "zeros": lambda rng, n, spec: np.zeros(n),
}


@lru_cache(maxsize=None)
def _discrete(system: str, method: str, dt: float, params: tuple) -> Callable:
    """One dynamics function per (system, integrator, dt, parameters): the jit caches key on it,
    so building a problem again (a new x0, a new horizon) never recompiles."""
    from ..systems import discretize  # noqa: PLC0415  (the integrators: only to build a problem)

    ode, p = _tables()["SYSTEMS"][system].ode, dict(params)
    return discretize(lambda x, u: ode(x, u, p), dt, method)


def dynamics_for(system: str, method: str, params: dict, dt: float = 0.1) -> Callable:
    """``f(x, u, t)``: ``system``'s vector field with ``params``, discretised by ``method``."""
    return _discrete(system, method, float(dt), tuple(sorted(params.items())))


_OPS = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.floordiv,
        ast.FloorDiv: operator.floordiv}


def step_index(expr, N: int) -> int:
    """A step written as an integer or an expression in ``N`` (``"N/2 + 1"``; ``/`` rounds down)."""
    if isinstance(expr, (int, np.integer)) and not isinstance(expr, bool):
        return int(expr)

    def ev(node):
        if isinstance(node, ast.Expression):
            return ev(node.body)
        if isinstance(node, ast.Constant) and isinstance(node.value, int) and not isinstance(node.value, bool):
            return node.value
        if isinstance(node, ast.Name) and node.id == "N":
            return N
        if isinstance(node, ast.BinOp) and type(node.op) in _OPS:
            return _OPS[type(node.op)](ev(node.left), ev(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -ev(node.operand)
        raise ValueError
    try:
        return int(ev(ast.parse(str(expr), mode="eval")))
    except (ValueError, SyntaxError, ZeroDivisionError):
        raise ValueError(f"a step must be an integer or an expression in N such as N/2 + 1, got {expr!r}") from None


def _mapping(data: dict, key: str) -> dict:
    value = data.get(key) or {}
    if not isinstance(value, dict):
        raise ValueError(f"{key} must be a mapping, got {value!r}")
    return value


def _system_params(name: str, defaults: dict, params: dict) -> dict:
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        has = f"this system has {sorted(defaults)}" if defaults else f"{name} has none"
        raise ValueError(f"unknown parameter(s) {unknown}; {has}")
    return {**defaults, **{k: float(v) for k, v in params.items()}}


def _x0(x0, n: int, system: str) -> np.ndarray:
    if x0 is None:
        return np.zeros(n)
    x = np.asarray(x0, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"x0 has shape {x.shape}, expected ({n},): the {system} state is {n}-D")
    return x


def _goal(default, goal, n: int) -> np.ndarray:
    """The state-space goal: the default, or a user's (a full state, or its leading coordinates)."""
    base = np.zeros(n)
    for g in (default, goal):
        if g is None:
            continue
        g = np.asarray(g, dtype=float).reshape(-1)
        if g.size > n or g.size == 0:
            raise ValueError(f"goal has {g.size} entries, expected 1..{n} (the state is {n}-D)")
        base = np.concatenate([g, base[g.size:]])
    return base


def _reference_map(spec, n: int) -> np.ndarray:
    if spec in (None, "all"):
        return np.eye(n)
    rows = [int(i) for i in spec]
    if not rows or any(not 0 <= i < n for i in rows):
        raise ValueError(f"reference must be 'all' or state indices in 0..{n - 1}, got {spec!r}")
    return np.eye(n)[rows]


def _bounds(items, q: int, N: int) -> tuple[AffineConstraint, ...]:
    out = []
    for i, b in enumerate(items or []):
        if not isinstance(b, dict) or "axis" not in b:
            raise ValueError(f"constraints.bounds[{i}] needs at least 'axis' and one of 'lower'/'upper'")
        axis = int(b["axis"])
        if not 0 <= axis < q:
            raise ValueError(f"constraints.bounds[{i}].axis {axis} out of range for a {q}-D reference")
        first, last = (step_index(s, N) for s in (b.get("steps") or [1, N]))
        e = np.eye(q)[axis]
        G, h = [], []
        if b.get("upper") is not None:
            G.append(e), h.append(float(b["upper"]))
        if b.get("lower") is not None:
            G.append(-e), h.append(-float(b["lower"]))
        if not G:
            raise ValueError(f"constraints.bounds[{i}] has neither 'lower' nor 'upper'")
        out.append(AffineConstraint(G=np.array(G), h=np.array(h), steps=tuple(range(first, last + 1)),
                                    name=str(b.get("name", f"bound {i} on axis {axis}"))))
    return tuple(out)


def _input_box(spec, m: int) -> InputBox | None:
    if spec is None:
        return None
    lo = [(-np.inf if v is None else float(v)) for v in spec.get("lower", [None] * m)]
    hi = [(np.inf if v is None else float(v)) for v in spec.get("upper", [None] * m)]
    if len(lo) != m or len(hi) != m:
        raise ValueError(f"constraints.input needs {m} lower and {m} upper entries")
    return InputBox(lower=np.array(lo), upper=np.array(hi), name=str(spec.get("name", "input limit")))


def _constraints(cons: dict, q: int, m: int, N: int) -> dict:
    bad = set(cons) - CONSTRAINT_KEYS
    if bad:
        raise ValueError(f"unknown constraint kind(s) {sorted(bad)}; allowed: {sorted(CONSTRAINT_KEYS)}")
    obstacles = tuple(Rectangle(lower=tuple(o["lower"]), upper=tuple(o["upper"]), axes=tuple(o.get("axes", (0, 1))),
                                name=str(o.get("name", f"obstacle {i}")))
                      for i, o in enumerate(cons.get("obstacles") or []))
    workspace = None
    if cons.get("workspace"):
        workspace = (np.asarray(cons["workspace"]["lower"], float), np.asarray(cons["workspace"]["upper"], float))
    elif obstacles:
        workspace = (-np.full(q, DEFAULT_WORKSPACE), np.full(q, DEFAULT_WORKSPACE))
    return dict(state_constraints=_bounds(cons.get("bounds"), q, N), obstacles=obstacles, workspace=workspace,
                input_box=_input_box(cons.get("input"), m))


def system_of(data: dict) -> tuple[str, System]:
    name = data.get("system")
    if name not in SYSTEM_NAMES:
        raise ValueError(f"unknown system {name!r}; known: {', '.join(SYSTEM_NAMES)}")
    return name, _tables()["SYSTEMS"][name]


def _free_state_cost(weight: float, C: np.ndarray, N: int, state_goal) -> dict:
    """``costs.free``: the weight of a cost toward the goal state on the state coordinates the
    reference leaves free (no row of ``C`` reads them), at every step: ``Qx``, ``x_ref``."""
    if not weight:
        return {}
    if not (np.isfinite(weight) and weight > 0):
        raise ValueError(f"costs.free must be a number > 0, got {weight:g}")
    if state_goal is None:
        raise ValueError("costs.free needs a goal state (a tracked signal gives none)")
    free = ~np.any(np.asarray(C) != 0, axis=0)
    Qx = np.tile(weight * np.diag(free.astype(float)), (N + 1, 1, 1))
    return {"Qx": Qx, "x_ref": np.asarray(state_goal, dtype=float)}


def build(data: dict, x0=None, horizon=None, cost_form=None, goal=None, mujoco_model=None, **params) -> Problem:
    """The :class:`~lca_ros.core.problem.Problem` a file describes, with the build overrides
    (``x0``, ``horizon``, ``cost_form``, ``goal``, ``mujoco_model``, system ``params``) over its own values."""
    sys_name, system = system_of(data)
    p = _system_params(sys_name, system.params, {**_mapping(data, "params"), **params})
    N = int(data["horizon"] if horizon is None else horizon)
    C = _reference_map(data.get("reference"), system.n)
    q = C.shape[0]
    costs = {"stage": 0.1, "terminal": 1000.0, "input": 0.01, **_mapping(data, "costs")}
    cost_form = cost_form or data.get("cost_form") or "goal"
    if cost_form not in COST_FORMS:
        raise ValueError(f"unknown cost_form {cost_form!r}; expected one of {list(COST_FORMS)}")
    success = {"indices": list(range(system.n)), "angles": [], "radius": 0.5, **_mapping(data, "success")}
    index = tuple(int(i) for i in success["indices"])
    Q = np.concatenate([np.tile(float(costs["stage"]) * np.eye(q), (N, 1, 1)),
                        float(costs["terminal"]) * np.eye(q)[None]])
    if data.get("track"):
        if goal is not None:
            raise ValueError(f"{data.get('name', sys_name)} tracks the {data['track']} s_t: it takes no goal")
        signals = _tables()["SIGNALS"]
        if data["track"] not in signals:
            raise ValueError(f"unknown track signal {data['track']!r}; known: {', '.join(signals)}")
        g = signals[data["track"]](N)
        final = np.asarray(g[-1], dtype=float)
    else:
        state_goal = _goal(data.get("goal"), goal, system.n)
        g = np.tile(C @ state_goal, (N + 1, 1))
        if cost_form == "authors":
            g[:N] = 0.0
        final = state_goal[list(index)]
    u_ref = _tables()["INPUT_REFERENCES"][data.get("input_reference") or "zero"](system, p)
    free = _free_state_cost(float(costs.get("free", 0.0)), C, N, None if data.get("track") else state_goal)
    fields = dict(
        name=str(data.get("name", sys_name)), x0=_x0(x0, system.n, sys_name), horizon=N, m=system.m, C=C, Q=Q,
        goal_ref=g, R=float(costs["input"]) * np.eye(system.m), u_ref=u_ref, goal=final, goal_index=index,
        angle_index=tuple(int(i) for i in success["angles"]), success_radius=float(success["radius"]),
        dt=float(data.get("dt", 0.1)), mujoco_model=_model_name(mujoco_model or data.get("mujoco_model")),
        **_constraints(_mapping(data, "constraints"), q, system.m, N), **free,
    )
    if system.ode is None:  # a discrete linear system: exact step, A and B (and H with noise)
        noise = data.get("noise")
        H = None if noise is None else float(noise) * np.eye(system.n)
        return Problem(dynamics=system.step, A=system.A, B=system.B, H=H, **fields)
    method = data.get("integrator") or "euler"
    return Problem(dynamics=dynamics_for(sys_name, method, p, fields["dt"]), ode=system.ode, integrator=method,
                   params=p, **fields)


def _model_name(v) -> str | None:
    """``mujoco_model``: a file name or path (a string), or None."""
    if v is None or (isinstance(v, str) and v):
        return v
    raise ValueError(f"mujoco_model must be an MJCF file name or path, got {v!r}")


def sample_x0(data: dict, rng: np.random.Generator) -> np.ndarray:
    """One draw of the file's ``initial_state`` distribution (a fixed ``x0`` where it gives one)."""
    _, system = system_of(data)
    if data.get("x0") is not None:
        return np.asarray(data["x0"], dtype=float)
    spec = _mapping(data, "initial_state") or {"distribution": "zeros"}
    kind = spec.get("distribution", "zeros")
    if kind not in SAMPLERS:
        raise ValueError(f"unknown initial_state distribution {kind!r}; known: {', '.join(SAMPLERS)}")
    return np.asarray(SAMPLERS[kind](rng, system.n, spec), dtype=float)


def over(base: dict, changes: dict) -> dict:
    """A user's file (``changes``) over a built-in's data: keys replace the built-in's; ``params``,
    ``options``, ``costs`` and ``success`` merge; constraint ``bounds`` and ``obstacles`` add to the built-in's."""
    out = {**base, **{k: v for k, v in changes.items() if k != "scenario"}}
    if changes.get("goal") is not None and base.get("goal") is not None:  # leading coordinates of the built-in's
        g, g0 = list(np.ravel(changes["goal"])), list(np.ravel(base["goal"]))
        out["goal"] = g + g0[len(g):]
    for key in ("params", "options", "costs", "success"):
        if key in changes:
            out[key] = {**_mapping(base, key), **_mapping(changes, key)}
    if "constraints" in changes:
        cons, new = dict(_mapping(base, "constraints")), _mapping(changes, "constraints")
        for kind, value in new.items():
            cons[kind] = (list(cons.get(kind) or []) + list(value or [])) if kind in ("bounds", "obstacles") else value
        out["constraints"] = cons
    return out
