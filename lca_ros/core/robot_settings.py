"""The stand-in robot's settings, declared once (:mod:`.settings`): :class:`RobotSettings`, without JAX.

The robot itself is :mod:`.robot` (which re-exports the class); this module imports the
declarations only, so that ``--set`` is checked before anything heavy loads.
"""

from __future__ import annotations

from dataclasses import dataclass

from .settings import check_value, setting, settings_of

__all__ = ["RobotSettings"]


@dataclass(frozen=True)
class RobotSettings:
    """The stand-in robot's settings (its node's read-only ROS parameters)."""

    robot_rate_hz: float = setting(50.0, "stand-in robot: integration steps and odometry messages per second (real "
                                   "time)", "[0.001, 10000]", owner="robot", read_only=True)
    robot_lockstep: bool = setting(False, "stand-in robot: one step of the plant's integrator (dt, plant_substeps) "
                                   "per command, its odometry right after (simulated time; false: real time)",
                                   owner="robot", read_only=True)
    robot_latency: float = setting(0.0, "stand-in robot: seconds between a command's arrival and its application "
                                   "(real time)", "[0, 60]", owner="robot", read_only=True)
    robot_noise_std: float = setting(0.0, "stand-in robot: std of Gaussian noise added to (x, y, theta) each step",
                                     "[0, 1e6]", owner="robot", read_only=True)
    robot_noise_seed: int = setting(0, "stand-in robot: seed of its noise", "[0, 2147483647]", owner="robot",
                                    read_only=True)
    robot_cmd_timeout: float = setting(0.5, "stand-in robot: with no command for this many seconds it stops, as a "
                                       "base does (0: never; real time)", "[0, 1e6]", owner="robot", read_only=True)
    robot_odom_fault: float = setting(0.0, "stand-in robot: seconds after its first command at which its odometry "
                                      "stops, commands still taken (a sensor fault; 0: never)", "[0, 1e6]",
                                      owner="robot", read_only=True)

    robot_sim: str = setting("kinematic", "stand-in robot: what it is, the kinematic unicycle or a differential-drive "
                             "base on MuJoCo (robot_model; docs/robot.md)", choices=("kinematic", "mujoco"),
                             owner="robot", read_only=True)
    robot_model: str = setting("diffdrive.xml", "stand-in robot, robot_sim=mujoco: the base's MJCF file (a bare name: "
                               "sim/models/NAME)", owner="robot", read_only=True)
    robot_odom_source: str = setting("truth", "stand-in robot, robot_sim=mujoco: its odometry, the chassis' true pose "
                                     "or dead reckoning from the wheels' joint angles (drifts when they slip)",
                                     choices=("truth", "encoders"), owner="robot", read_only=True)
    robot_wheel_friction: float = setting(0.0, "stand-in robot, robot_sim=mujoco: the tires' and the floor's sliding "
                                          "friction (0: the model's)", "[0, 10]", owner="robot", read_only=True)
    robot_torque_limit: float = setting(0.0, "stand-in robot, robot_sim=mujoco: each wheel motor's torque limit, N m "
                                        "(0: the model's)", "[0, 1e6]", owner="robot", read_only=True)

    def __post_init__(self):
        for name, s in settings_of(self).items():
            object.__setattr__(self, name, check_value(s, getattr(self, name)))
