"""The simulated plant, pure: its settings, its true one-step map, its noise and the violation measure.

The plant executes a plan's law (:mod:`.execution`) against its own dynamics: RK4 with
``plant_substeps`` sub-steps of the system's ODE (``plant_integrator="rk4"``), or the solver's own
discretisation (``"model"``; linear systems always ``A x + B u``; ``"mujoco"``: a physics engine's step, which
lives outside the core, :mod:`lca_ros.mujoco.plant`), with its parameters scaled by
``mismatch`` (``{m_p: 1.1}``; :data:`INPUT_GAIN` scales every input) and seeded process noise.
:class:`PlantSettings` declares every setting once (:mod:`.settings`; in :mod:`.plant_settings`, without
JAX); its defaults are the data file ``sim/plant.yaml`` (:func:`lca_ros.scenarios.plant_settings`). The
node graph's plant, the closed-loop study and the launcher's pre-flight checks all use this module.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..systems.integrators import discretize
from .plant_settings import INPUT_GAIN, INTEGRATORS, MPC_MODES, PlantSettings, check_mismatch
from .problem import Problem

__all__ = ["INPUT_GAIN", "MPC_MODES", "PlantSettings", "ProcessNoise", "check_mismatch", "check_mpc", "check_plant",
           "hold_steps", "make_step", "violation"]

def make_step(problem: Problem, integrator: str = "rk4", substeps: int = 10,
              mismatch: dict | None = None) -> Callable:
    """The true one-step map ``x_{t+1} = F(x_t, u_t)`` (noise-free; numpy in, numpy out).

    ``mismatch`` scales the system's parameters (``{m_p: 1.1}``); its key :data:`INPUT_GAIN`
    scales every input the plant receives (``F(x, g u)``; any system, the linear ones included).
    Every factor must be a finite number > 0 (ValueError)."""
    mismatch = dict(mismatch or {})
    check_plant(problem, integrator, mismatch)
    gain = float(mismatch.pop(INPUT_GAIN, 1.0))
    step = _model_step(problem, integrator, substeps, mismatch)
    if gain == 1.0:
        return step
    return lambda x, u: step(x, gain * np.asarray(u, dtype=float))


def check_plant(problem: Problem, integrator: str = "rk4", mismatch: dict | None = None) -> None:
    """ValueError for a plant :func:`make_step` would refuse (the mismatch's factors and keys, the
    integrator), without building it (no JAX: the launcher checks its nodes' settings with it)."""
    mismatch = dict(mismatch or {})
    check_mismatch(mismatch)
    mismatch.pop(INPUT_GAIN, None)
    if problem.is_linear:
        if mismatch:
            raise ValueError(f"mismatch {sorted(mismatch)}: {problem.name} is linear and has no parameters")
        return
    unknown = sorted(set(mismatch) - set(problem.params))
    if unknown:
        raise ValueError(f"mismatch: unknown parameter(s) {unknown}; {problem.name} has {sorted(problem.params)}")
    if integrator == "mujoco":
        raise ValueError("plant_integrator mujoco: the plant's stepper is lca_ros.mujoco.plant.MujocoStepper")
    if integrator not in INTEGRATORS:
        raise ValueError(f"plant_integrator must be one of {list(INTEGRATORS)}, got {integrator!r}")


def _model_step(problem: Problem, integrator: str, substeps: int, mismatch: dict) -> Callable:
    """:func:`make_step` without the input gain (its settings checked: :func:`check_plant`)."""
    import jax  # noqa: PLC0415  (JAX where a step is made, not where a plant's settings are checked)

    from .. import _jax  # noqa: F401, PLC0415  (float64 and the compile cache before any tracing)

    if problem.is_linear:
        A, B = np.asarray(problem.A, dtype=float), np.asarray(problem.B, dtype=float)
        return lambda x, u: A @ x + B @ u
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
