"""A robot the graph does not simulate, pure: the command it gets, the state it reports, the
closed loop over them, and the stand-in diff-drive robot's settings and integrator.

``plant_interface=robot`` (unicycle problems: ``x = (p_x, p_y, theta)``, ``u = (v, omega)``): the
plan's law goes out as a velocity command (``linear.x = v``, ``angular.z = omega``), clamped to
the problem's input box (:func:`clamp_command`; a non-finite input is a zero command), and the
state comes back from the odometry's pose (:func:`state_from_pose`: the yaw of its quaternion,
unwrapped to the turn nearest the last state, as the plan's heading is not wrapped).

:class:`MeasuredLoop` runs :class:`~.mpc.PlantLoop` on measurements instead of its own model:
each step the loop runs the law at the measured state; its model's prediction stands in for the
next state until the odometry reports it, and :meth:`MeasuredLoop.measure` then replaces it (the
state, the tracking error and the violation of that step). With the stand-in robot in lockstep
(one step of the built-in plant's integrator per command, then its odometry), that is the
built-in plant's closed loop. With ``mpc_margin`` > 0 the model error is measured there too
(:meth:`.mpc.PlantLoop.measure`: the measured state against the plan's state of its step), so a re-solve's
margin is the robot's error, not the prediction's (the loop's ticks measure nothing); a lockstep
re-solve (``mpc_lockstep``, asked after the step before it is measured) takes that step's error, a
real-time one (asked with the command, before its odometry) the errors up to the step before.

:class:`RobotSettings` are the stand-in robot node's (``lca-ros run robot unicycle``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from .mpc import PlantLoop, PlantStep
from .plant import violation
from .robot_settings import RobotSettings

__all__ = ["MeasuredLoop", "RobotSettings", "check_robot_problem", "clamp_command", "is_unicycle", "robot_step",
           "state_from_pose", "yaw_quaternion"]


def is_unicycle(problem) -> bool:
    """Whether ``problem`` is a unicycle's (``x = (x, y, theta)``, ``u = (v, omega)``): what a base executes."""
    return getattr(problem.ode, "__module__", "") == "lca_ros.systems.unicycle"


def check_robot_problem(problem) -> None:
    """``plant_interface=robot`` drives a differential-drive base: a unicycle problem (ValueError otherwise)."""
    if not is_unicycle(problem):
        raise ValueError(f"plant_interface=robot drives a differential-drive base (Twist/Odometry): it needs a "
                         f"unicycle problem (x, y, theta; u = v, omega), and {problem.name} is not one")


def clamp_command(u, input_box=None) -> tuple[float, float]:
    """``(v, omega)`` of input ``u`` within the problem's input box; a non-finite input is ``(0, 0)``."""
    u = np.asarray(u, dtype=float).reshape(-1)[:2]
    if u.shape[0] != 2 or not np.all(np.isfinite(u)):
        return 0.0, 0.0
    if input_box is not None:
        u = np.clip(u, np.asarray(input_box.lower, dtype=float), np.asarray(input_box.upper, dtype=float))
    return float(u[0]), float(u[1])


def yaw_quaternion(theta: float) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of a rotation by ``theta`` about z."""
    return 0.0, 0.0, math.sin(theta / 2.0), math.cos(theta / 2.0)


def state_from_pose(px, py, qx, qy, qz, qw, previous_theta: float | None = None) -> np.ndarray:
    """``(p_x, p_y, theta)`` of a pose: its yaw (ZYX) unwrapped to the turn nearest ``previous_theta``."""
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    if previous_theta is not None and math.isfinite(previous_theta):
        yaw += 2.0 * math.pi * round((previous_theta - yaw) / (2.0 * math.pi))
    return np.array([float(px), float(py), yaw])


class MeasuredLoop:
    """:class:`~.mpc.PlantLoop` on a measured plant (module docstring)."""

    def __init__(self, loop: PlantLoop) -> None:
        self.loop = loop
        self.u = None  # the input of the last step, to be sent
        # (the step awaiting its measurement, the plan's state it is compared with)
        self.pending = None
        loop.step_fn = self._predict
        loop.measures_here = False  # (its ticks step to the model's prediction: the odometry is measured instead)
        loop.noise = lambda x: x  # the noise is the robot's

    def _predict(self, x, u):
        self.u = np.asarray(u, dtype=float)
        return self.loop.predict(x, u)  # until the odometry says where the robot is

    def start(self, x) -> None:
        """The state before the first step (the first solve starts from it)."""
        self.loop.x = np.asarray(x, dtype=float)

    def command(self) -> PlantStep | None:
        """One step of the law at the state now (None: no step, see :meth:`PlantLoop.tick`);
        its input is :attr:`u`, its state a prediction until :meth:`measure`."""
        if self.pending is not None:
            raise RuntimeError("a step awaits its measurement")
        step = self.loop.tick()
        if step is not None:
            plan = self.loop.plan
            self.pending = (step, np.asarray(plan["x"][min(self.loop.plan_t, plan["end"])], dtype=float))
        return step

    def measure(self, x) -> PlantStep | None:
        """The measured state now: the state of the pending step (returned, measured), or of no step."""
        loop, x = self.loop, np.asarray(x, dtype=float)
        loop.x = x
        if self.pending is None:
            return None
        (step, ref), self.pending = self.pending, None
        err = float(np.linalg.norm(x - ref))
        viol = violation(loop.problem, x, min(step.t, loop.problem.N))
        loop.measure(x, ref)  # the model error of the measured state (its tick measured nothing: a prediction)
        loop.errors[-1], loop.violations[-1] = err, viol
        return dataclasses.replace(step, x=x, tracking_error=err, violation=viol)


def robot_step(problem, dt: float, substeps: int = 10):
    """The stand-in robot's real-time step: RK4 (``substeps``) of the unicycle over ``dt`` seconds."""
    import jax  # noqa: PLC0415  (jit only where the robot runs)

    from .. import _jax  # noqa: F401, PLC0415  (float64 and the compile cache before any tracing)
    from ..systems.integrators import discretize  # noqa: PLC0415  (as above)

    ode = problem.ode
    f = jax.jit(lambda x, u: discretize(lambda x, u: ode(x, u), float(dt), "rk4", int(substeps))(x, u, 0))
    return lambda x, u: np.asarray(f(np.asarray(x, dtype=float), np.asarray(u, dtype=float)))
