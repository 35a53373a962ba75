"""The simulated plant, pure: its settings, its true one-step map, its noise and the violation measure.

The plant executes a plan's law (:mod:`.execution`) against its own dynamics: RK4 with
``plant_substeps`` sub-steps of the system's ODE (``plant_integrator="rk4"``), or the solver's own
discretisation (``"model"``; linear systems always ``A x + B u``), with its parameters scaled by
``mismatch`` (``{m_p: 1.1}``; :data:`INPUT_GAIN` scales every input) and seeded process noise.
:class:`PlantSettings` declares every setting once (:mod:`.settings`); its defaults are the data
file ``sim/plant.yaml`` (:func:`lca_ros.scenarios.plant_settings`). The node graph's plant, the
closed-loop study and the launcher's pre-flight checks all use this module.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import jax
import numpy as np

from ..systems.integrators import discretize
from .problem import Problem
from .settings import check_value, setting, settings_of

__all__ = ["INPUT_GAIN", "MPC_MODES", "PlantSettings", "ProcessNoise", "check_mismatch", "check_mpc", "hold_steps",
           "make_step", "violation"]

#: The ``mismatch`` key that scales the plant's inputs (a gain error of the actuators).
INPUT_GAIN = "u_gain"
MPC_MODES = ("shrinking", "receding")
INTEGRATORS = ("rk4", "model")
INTERFACES = ("sim", "robot")
_ = dataclasses.MISSING  # a plant setting's default is the data file's


@dataclass(frozen=True)
class PlantSettings:
    """The plant's settings (the plant node's read-only ROS parameters); see the module docstring."""

    mpc: bool = setting(_, "receding horizon: re-solve every mpc_every steps (--mpc)", owner="plant", read_only=True)
    mpc_mode: str = setting(_, "'shrinking' (re-solve the remaining steps to the final time) or 'receding' (the "
                            "same horizon from every state)", choices=MPC_MODES, owner="plant", read_only=True)
    mpc_hold: float = setting(_, "shrinking: seconds the last feedback law holds the plan's final state after the "
                              "final time", "[0, 1e6]", owner="plant", read_only=True)
    mpc_every: int = setting(_, "re-solve every this many plant steps", "[1, 1000000]", owner="plant", read_only=True)
    mpc_steps: int = setting(_, "receding: closed-loop length in steps (0: twice the horizon)", "[0, 100000000]",
                             owner="plant", read_only=True)
    mpc_max_iters: int = setting(_, "ADMM iterations per re-solve (0: no cap)", "[0, 10000000]", owner="plant",
                                 read_only=True)
    mpc_deadline: float = setting(_, "a re-solve's time budget, as a fraction of the time to the next boundary "
                                  "(0: none)", "[0, 1]", owner="plant", read_only=True)
    mpc_lockstep: bool = setting(_, "simulated time: at each re-solve the plant waits for its plan, planned from the "
                                 "state now (false: wall clock, a late re-solve is an overrun)", owner="plant",
                                 read_only=True)
    plant_rate_hz: float = setting(_, "plant steps per second (wall clock)", "[0.001, 10000]", owner="plant",
                                   read_only=True)
    plant_integrator: str = setting(_, "'rk4' (plant_substeps per step) or 'model' (the solver's discretisation)",
                                    choices=INTEGRATORS, owner="plant", read_only=True)
    plant_substeps: int = setting(_, "RK4 substeps per plant step", "[1, 10000]", owner="plant", read_only=True)
    mismatch: dict = setting(_, "system parameters scaled in the plant, a YAML mapping, e.g. {m_p: 1.2} (u_gain: "
                             "every input)", owner="plant", read_only=True)
    noise: bool = setting(_, "process noise H w where the problem has H (linear2d-noise)", owner="plant",
                          read_only=True)
    noise_std: float = setting(_, "std of Gaussian noise added to the state each step", "[0, 1e6]", owner="plant",
                               read_only=True)
    noise_seed: int = setting(_, "seed of the process noise", "[0, 2147483647]", owner="plant", read_only=True)
    wait_launcher: bool = setting(_, "wait for the launcher before the first request (the launcher sets it)",
                                  owner="plant", read_only=True)
    exit_when_done: bool = setting(_, "end the plant's process once the closed loop is done and its summary "
                                   "delivered (lca.launch.py sets it: the launch ends with the plant)", owner="plant",
                                   read_only=True)
    plant_interface: str = setting(_, "'sim' (the plant simulates the system) or 'robot' (unicycle: it drives a robot "
                                   "it does not simulate: Twist on /cmd_vel, the state from Odometry on /odom, one "
                                   "step per dt)",
                                   choices=INTERFACES, owner="plant", read_only=True)
    odom_timeout: float = setting(_, "robot: odometry older than this many seconds stops the robot (a zero Twist) "
                                  "and aborts the run (stop_reason odom_stale)", "(0, 1e6]", owner="plant",
                                  read_only=True)
    odom_lockstep: bool = setting(_, "robot: each step waits for the odometry that answers its command (a stand-in "
                                  "robot with robot_lockstep; false: the latest odometry each tick)", owner="plant",
                                  read_only=True)

    def __post_init__(self):
        for name, s in settings_of(self).items():
            object.__setattr__(self, name, check_value(s, getattr(self, name)))
        check_mismatch(self.mismatch)


def check_mismatch(mismatch: dict) -> None:
    """Every factor a finite number > 0 (ValueError naming the bad ones)."""
    bad = {k: v for k, v in dict(mismatch or {}).items() if not (np.isfinite(v) and v > 0)}
    if bad:
        raise ValueError(f"mismatch factors must be > 0, got {bad}")


def make_step(problem: Problem, integrator: str = "rk4", substeps: int = 10,
              mismatch: dict | None = None) -> Callable:
    """The true one-step map ``x_{t+1} = F(x_t, u_t)`` (noise-free; numpy in, numpy out).

    ``mismatch`` scales the system's parameters (``{m_p: 1.1}``); its key :data:`INPUT_GAIN`
    scales every input the plant receives (``F(x, g u)``; any system, the linear ones included).
    Every factor must be a finite number > 0 (ValueError)."""
    mismatch = dict(mismatch or {})
    check_mismatch(mismatch)
    gain = float(mismatch.pop(INPUT_GAIN, 1.0))
    step = _model_step(problem, integrator, substeps, mismatch)
    if gain == 1.0:
        return step
    return lambda x, u: step(x, gain * np.asarray(u, dtype=float))


def _model_step(problem: Problem, integrator: str, substeps: int, mismatch: dict) -> Callable:
    """:func:`make_step` without the input gain."""
    if problem.is_linear:
        if mismatch:
            raise ValueError(f"mismatch {sorted(mismatch)}: {problem.name} is linear and has no parameters")
        A, B = np.asarray(problem.A, dtype=float), np.asarray(problem.B, dtype=float)
        return lambda x, u: A @ x + B @ u
    unknown = sorted(set(mismatch) - set(problem.params))
    if unknown:
        raise ValueError(f"mismatch: unknown parameter(s) {unknown}; {problem.name} has {sorted(problem.params)}")
    if integrator not in INTEGRATORS:
        raise ValueError(f"plant_integrator must be 'rk4' or 'model', got {integrator!r}")
    params = {k: v * float(mismatch.get(k, 1.0)) for k, v in problem.params.items()}
    if integrator == "model" and not mismatch:
        f = problem.dynamics
    else:
        ode = problem.ode
        f = discretize(lambda x, u: ode(x, u, params) if params else ode(x, u), problem.dt,
                       "rk4" if integrator == "rk4" else problem.integrator,
                       int(substeps) if integrator == "rk4" else 1)
    fj = jax.jit(lambda x, u: f(x, u, 0))
    return lambda x, u: np.asarray(fj(np.asarray(x, dtype=float), np.asarray(u, dtype=float)))


class ProcessNoise:
    """The plant's seeded process noise: ``H w`` (``noise``, where the problem has ``H``), then
    ``noise_std`` times a standard normal on every state coordinate, each step."""

    def __init__(self, problem: Problem, noise: bool, noise_std: float, rng: np.random.Generator) -> None:
        self.H = np.asarray(problem.H) if noise and problem.H is not None else None
        self.std, self.rng = float(noise_std), rng

    def __call__(self, x) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if self.H is not None:
            x = x + self.H @ self.rng.standard_normal(self.H.shape[1])
        if self.std > 0:
            x = x + self.std * self.rng.standard_normal(x.shape[0])
        return x


def hold_steps(hold_s, dt) -> int:
    """Plant steps of a hold of ``hold_s`` seconds at sampling time ``dt`` (rounded; ValueError
    for a negative or non-finite hold)."""
    hold_s = float(hold_s)
    if not (np.isfinite(hold_s) and hold_s >= 0):
        raise ValueError(f"mpc_hold must be a number of seconds >= 0, got {hold_s:g}")
    return int(round(hold_s / float(dt)))


def check_mpc(problem: Problem) -> None:
    """A receding horizon re-solves the same problem from later states: it needs a cost and
    constraints that do not depend on the time step (ValueError otherwise)."""
    varies = problem.time_invariant
    if varies is not None:
        raise ValueError(f"--mpc re-solves {problem.name} from later states with the same time-indexed "
                         f"problem, but {varies}; run it without --mpc")


def violation(problem: Problem, x, step: int) -> float:
    """Worst violation (> 0 violated) of the problem's state constraints/obstacles at ``C x``."""
    r = np.asarray(problem.C, dtype=float) @ np.asarray(x, dtype=float)
    worst = -np.inf
    for con in problem.state_constraints:
        if step in con.steps:
            worst = max(worst, float(np.max(np.asarray(con.G) @ r - np.asarray(con.h))))
    for ob in problem.obstacles:
        worst = max(worst, float(ob.depth(r[None])[0]))
    return worst
