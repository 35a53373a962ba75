"""The paper's scenarios as data, and the registry that names them.

A :class:`Scenario` builds a :class:`~lca_ros.core.problem.Problem` from a few knobs
(``x0``, ``horizon``, ``cost_form``, system parameters) and says how its initial states are
drawn. ``initial_states(name, count, seed)`` is the one place initial states come from, so
``lca-ros solve --ic k --seed s`` and the k-th row of an experiment use the same state.

Costs (appendix): ``Q_t = 0.1 I`` for ``t < N``, ``Q_N = 1000 I``, ``R = 0.01 I``, ``rho0 = 25``.
``cost_form="goal"`` (default) penalises the deviation from the goal at every step, as the
iLQR baseline does; ``cost_form="authors"`` is the authors' code: stage references pulled
toward the origin and only the terminal one toward the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Callable

import numpy as np

from ..core.admm import ADMMOptions
from ..core.problem import AffineConstraint, InputBox, Problem, Rectangle
from ..systems import cartpole, discretize, linear2d, quadrotor, unicycle

COST_FORMS = ("goal", "authors")


@dataclass(frozen=True)
class Scenario:
    """A named problem family. ``build(x0=None, horizon=None, cost_form="goal", **params)``."""

    name: str
    summary: str
    build: Callable[..., Problem]
    sample_x0: Callable[[np.random.Generator], np.ndarray]
    options: ADMMOptions = ADMMOptions()
    baseline_iters: int = 200
    params: dict = field(default_factory=dict)


def _weights(N: int, dim: int, cost_form: str, goal: np.ndarray, stage=0.1, terminal=1000.0):
    if cost_form not in COST_FORMS:
        raise ValueError(f"unknown cost_form {cost_form!r}; expected one of {list(COST_FORMS)}")
    Q = np.concatenate([np.tile(stage * np.eye(dim), (N, 1, 1)), terminal * np.eye(dim)[None]])
    g = np.tile(np.asarray(goal, dtype=float), (N + 1, 1))
    if cost_form == "authors":
        g[:N] = 0.0
    return Q, g


_ODES = {"cartpole": cartpole.ode, "unicycle": unicycle.ode, "quadrotor": quadrotor.ode}


@lru_cache(maxsize=None)
def _discrete(system: str, method: str, params: tuple) -> Callable:
    """One dynamics function per (system, integrator, parameters): the jit caches key on it,
    so building a problem again (a new x0, a new horizon) never recompiles."""
    ode, p = _ODES[system], dict(params)
    return discretize(lambda x, u: ode(x, u, p), 0.1, method)


def dynamics_for(system: str, method: str, params: dict) -> Callable:
    return _discrete(system, method, tuple(sorted(params.items())))


def _x0(x0, n: int, system: str) -> np.ndarray:
    if x0 is None:
        return np.zeros(n)
    x = np.asarray(x0, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"x0 has shape {x.shape}, expected ({n},): the {system} state is {n}-D")
    return x


def _goal(default: np.ndarray, goal) -> np.ndarray:
    """The state-space goal: the default, or a user's (a full state, or its leading coordinates)."""
    if goal is None:
        return default
    g = np.asarray(goal, dtype=float).reshape(-1)
    if g.size > default.size or g.size == 0:
        raise ValueError(f"goal has {g.size} entries, expected 1..{default.size} (the state is {default.size}-D)")
    return np.concatenate([g, default[g.size:]])


def _system_params(defaults: dict, params: dict) -> dict:
    unknown = sorted(set(params) - set(defaults))
    if unknown:
        raise ValueError(f"unknown parameter(s) {unknown}; this system has {sorted(defaults)}")
    return {**defaults, **{k: float(v) for k, v in params.items()}}


# ---- linear 2-D (eq. 19) ------------------------------------------------------------------
def _linear2d(noise: bool):
    def build(x0=None, horizon=None, cost_form="goal", goal=None, **params) -> Problem:
        if params:
            raise ValueError(f"unknown parameter(s) {sorted(params)}; linear2d has none")
        if goal is not None:
            raise ValueError("linear2d tracks the circle s_t: it takes no goal")
        N = 20 if horizon is None else int(horizon)
        s = linear2d.reference_signal(N)
        return Problem(
            name="linear2d-noise" if noise else "linear2d", dynamics=linear2d.step,
            x0=_x0(x0, 2, "linear2d"), horizon=N, m=2, C=np.eye(2),
            Q=np.tile(np.eye(2), (N + 1, 1, 1)), goal_ref=s, R=0.001 * np.eye(2), u_ref=np.zeros(2),
            goal=s[-1], goal_index=(0, 1), A=linear2d.A, B=linear2d.B,
            H=linear2d.H if noise else None, dt=1.0,
        )

    return build


# ---- cart-pole (eq. 20) ---------------------------------------------------------------------
CARTPOLE_GOAL = np.array([0.0, np.pi, 0.0, 0.0])
CARTPOLE_RK4 = {"force_limit": 100.0, "horizon": 40}  # the paper's horizon, a force that can swing up


def _cartpole(method: str):
    defaults = dict(cartpole.PARAMS)
    if method == "rk4":
        defaults["force_limit"] = CARTPOLE_RK4["force_limit"]

    def build(x0=None, horizon=None, cost_form="goal", goal=None, **params) -> Problem:
        p = _system_params(defaults, params)
        N = (40 if method == "euler" else CARTPOLE_RK4["horizon"]) if horizon is None else int(horizon)
        goal = _goal(CARTPOLE_GOAL, goal)
        Q, g = _weights(N, 4, cost_form, goal)
        return Problem(
            name="cartpole" if method == "euler" else "cartpole-rk4",
            dynamics=dynamics_for("cartpole", method, p),
            x0=_x0(x0, 4, "cartpole"), horizon=N, m=1, C=np.eye(4),
            Q=Q, goal_ref=g, R=0.01 * np.eye(1), u_ref=np.zeros(1), goal=goal,
            goal_index=(0, 1, 2, 3), angle_index=(1,), ode=cartpole.ode, integrator=method, params=p,
        )

    return build


# ---- unicycle -------------------------------------------------------------------------------
UNICYCLE_GOAL = np.array([3.0, 2.0, 0.0])
OBSTACLE = Rectangle(lower=(1.0, 0.5), upper=(1.5, 1.0), name="obstacle (1, 0.5)-(1.5, 1)")
SPEED_LIMIT = 7.0


def corridor(N: int, q: int) -> tuple[AffineConstraint, AffineConstraint]:
    """The paper's corridor: ``0 <= r_1 <= 1`` for steps ``1..N/2``, ``1.5 <= r_2 <= 2.5`` after."""
    e1, e2 = np.eye(q)[0], np.eye(q)[1]
    half = N // 2
    return (
        AffineConstraint(G=np.stack([e1, -e1]), h=np.array([1.0, 0.0]), steps=tuple(range(1, half + 1)),
                         name="corridor x in [0, 1]"),
        AffineConstraint(G=np.stack([e2, -e2]), h=np.array([2.5, -1.5]), steps=tuple(range(half + 1, N + 1)),
                         name="corridor y in [1.5, 2.5]"),
    )


def _unicycle(name, low_order=False, with_corridor=False, speed=False, obstacle=False):
    def build(x0=None, horizon=None, cost_form="goal", goal=None, **params) -> Problem:
        if params:
            raise ValueError(f"unknown parameter(s) {sorted(params)}; unicycle has none")
        N = 20 if horizon is None else int(horizon)
        C = np.eye(3)[:2] if low_order else np.eye(3)
        q = C.shape[0]
        goal = _goal(UNICYCLE_GOAL, goal)
        Q, g = _weights(N, q, cost_form, (C @ goal))
        ws = None
        if obstacle:
            bound = np.array([10.0, 10.0, 4 * np.pi])[:q]
            ws = (-bound, bound)
        return Problem(
            name=name, dynamics=dynamics_for("unicycle", "euler", {}),
            x0=_x0(x0, 3, "unicycle"), horizon=N, m=2, C=C, Q=Q, goal_ref=g,
            R=0.01 * np.eye(2), u_ref=np.zeros(2), goal=goal[:2], goal_index=(0, 1),
            state_constraints=corridor(N, q) if with_corridor else (),
            input_box=InputBox(lower=np.array([-SPEED_LIMIT, -np.inf]), upper=np.array([SPEED_LIMIT, np.inf]),
                               name=f"speed limit |v| <= {SPEED_LIMIT:g}") if speed else None,
            obstacles=(OBSTACLE,) if obstacle else (), workspace=ws, ode=unicycle.ode, integrator="euler",
        )

    return build


# ---- quadrotor ------------------------------------------------------------------------------
QUADROTOR_GOAL = np.concatenate([[3.0, 2.0, 1.5], np.zeros(9)])


def _quadrotor(low_order=False):
    def build(x0=None, horizon=None, cost_form="goal", goal=None, **params) -> Problem:
        p = _system_params(quadrotor.PARAMS, params)
        N = 20 if horizon is None else int(horizon)
        C = np.eye(12)[:3] if low_order else np.eye(12)
        goal = _goal(QUADROTOR_GOAL, goal)
        Q, g = _weights(N, C.shape[0], cost_form, C @ goal)
        return Problem(
            name="quadrotor-loworder" if low_order else "quadrotor",
            dynamics=dynamics_for("quadrotor", "euler", p),
            x0=_x0(x0, 12, "quadrotor"), horizon=N, m=4, C=C, Q=Q, goal_ref=g,
            R=0.01 * np.eye(4), u_ref=quadrotor.hover_input(p), goal=goal[:3], goal_index=(0, 1, 2),
            ode=quadrotor.ode, integrator="euler", params=p,
        )

    return build


def _normal(n):
    return lambda rng: rng.standard_normal(n)


def _zeros(n):
    return lambda rng: np.zeros(n)


SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in [
        Scenario("linear2d", "2-D linear system (eq. 19) tracking a circle; exact LQR tracker", _linear2d(False), _zeros(2)),
        Scenario("linear2d-noise", "linear2d with process noise H = 0.1 I; closed loop adds -K_LQR (x - x^d)",
                 _linear2d(True), _zeros(2)),
        # mu = 3: with Boyd's mu = 10 the two residuals of this model stay within a factor 10 of
        # each other for hundreds of iterations, rho never moves and ADMM creeps at a fixed rate.
        Scenario("cartpole", "cart-pole swing-up, the authors' Euler model (m_c=10, 5 tanh(u) force), N=40",
                 _cartpole("euler"), lambda rng: rng.uniform(0.0, 1.0, 4), options=ADMMOptions(mu=3.0)),
        Scenario("cartpole-rk4", f"cart-pole with RK4 integration, N={CARTPOLE_RK4['horizon']}, force limit "
                 f"{CARTPOLE_RK4['force_limit']:g} N: a physically achievable swing-up",
                 _cartpole("rk4"), lambda rng: rng.uniform(0.0, 1.0, 4)),
        Scenario("unicycle", "unicycle to (3, 2), full-order reference", _unicycle("unicycle"), _normal(3)),
        Scenario("unicycle-corridor", "unicycle with the paper's corridor constraints", _unicycle('unicycle-corridor', with_corridor=True),
                 _normal(3)),
        Scenario("unicycle-loworder", "unicycle planning in (x, y) only (eq. 21)", _unicycle('unicycle-loworder', low_order=True), _normal(3)),
        Scenario("unicycle-loworder-corridor", "low-order unicycle with the corridor",
                 _unicycle('unicycle-loworder-corridor', low_order=True, with_corridor=True), _normal(3)),
        Scenario("unicycle-loworder-corridor-speed", "low-order unicycle, corridor and |v| <= 7 (a = u, eq. 22)",
                 _unicycle('unicycle-loworder-corridor-speed', low_order=True, with_corridor=True, speed=True), _normal(3)),
        Scenario("unicycle-obstacle", "unicycle avoiding the rectangle (1, 0.5)-(1.5, 1) (big-M MIQP planner)",
                 _unicycle('unicycle-obstacle', obstacle=True), _normal(3)),
        Scenario("quadrotor", "12-state quadrotor to hover at (3, 2, 1.5)", _quadrotor(), _normal(12)),
        Scenario("quadrotor-loworder", "quadrotor planning in (x, y, z) only", _quadrotor(low_order=True), _normal(12)),
    ]
}


def get(name: str) -> Scenario:
    """The scenario called ``name``; ``ValueError`` listing the known names otherwise."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None


def initial_states(name: str, count: int, seed: int = 0) -> np.ndarray:
    """The first ``count`` initial states of scenario ``name`` drawn by ``default_rng(seed)``."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    sc = get(name)
    rng = np.random.default_rng(seed)
    return np.stack([np.asarray(sc.sample_x0(rng), dtype=float) for _ in range(count)])


def initial_state(name: str, ic: int = 0, seed: int = 0) -> np.ndarray:
    """The ``ic``-th (0-based) initial state of :func:`initial_states`."""
    if ic < 0:
        raise ValueError(f"--ic must be >= 0, got {ic}")
    return initial_states(name, ic + 1, seed)[ic]
