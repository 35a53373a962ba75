"""The plant's settings, declared once (:mod:`.settings`): :class:`PlantSettings`, without JAX.

The plant itself is :mod:`.plant` (which re-exports these names); its defaults are the data file
``sim/plant.yaml`` (:func:`lca_ros.scenarios.plant_settings`). This module imports numpy and the
declarations only, so that ``--set`` is checked before anything heavy loads.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .settings import check_value, setting, settings_of

__all__ = ["INPUT_GAIN", "INTEGRATORS", "INTERFACES", "MPC_MODES", "PlantSettings", "check_mismatch"]

#: The ``mismatch`` key that scales the plant's inputs (a gain error of the actuators).
INPUT_GAIN = "u_gain"
MPC_MODES = ("shrinking", "receding")
INTEGRATORS = ("rk4", "model", "mujoco")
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
    mpc_margin: float = setting(_, "tighten the planner's state constraints (and grow its obstacles) by this many "
                                "times the largest model error the plant has measured along their normals, the "
                                "state reached against the state its plan predicted (core/tighten.py; 0: the sets "
                                "as they are)", "[0, 1000]", owner="plant", read_only=True)
    mpc_lockstep: bool = setting(_, "simulated time: at each re-solve the plant waits for its plan, planned from the "
                                 "state now (false: wall clock, a late re-solve is an overrun)", owner="plant",
                                 read_only=True)
    plant_rate_hz: float = setting(_, "plant steps per second (wall clock)", "[0.001, 10000]", owner="plant",
                                   read_only=True)
    plant_integrator: str = setting(_, "'rk4' (plant_substeps per step), 'model' (the solver's discretisation) or "
                                    "'mujoco' (MuJoCo steps the scenario's mujoco_model, plant_substeps per step)",
                                    choices=INTEGRATORS, owner="plant", read_only=True)
    plant_substeps: int = setting(_, "RK4 (or MuJoCo) substeps per plant step", "[1, 10000]", owner="plant",
                                  read_only=True)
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
