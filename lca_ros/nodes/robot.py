"""``lca-ros run robot unicycle``: a stand-in differential-drive robot that speaks only Twist and Odometry.

What turtlesim or a Gazebo diff-drive plugin would be to the plant with ``plant_interface=robot``:
it takes ``geometry_msgs/Twist`` on ``/cmd_vel`` (``linear.x = v``, ``angular.z = omega``) and
reports ``nav_msgs/Odometry`` on ``/odom`` (best effort, sensor-data QoS; frame ``map``, child
``base_link``), from the scenario's x0 (``--ic``, ``--seed``), with its own integrator and the
settings of :class:`~lca_ros.core.robot.RobotSettings`.

Real time (the default): every ``1 / robot_rate_hz`` s it integrates the unicycle (RK4,
``plant_substeps``) over that time with the latest command that is ``robot_latency`` s old, adds
``robot_noise_std`` noise, and publishes its odometry stamped with the node's clock; with no
command for ``robot_cmd_timeout`` s it stops, as a base does.

Lockstep (``robot_lockstep``): each command is one step of the built-in plant's own map
(:func:`~lca_ros.core.plant.make_step`: ``plant_integrator``, ``plant_substeps``, ``mismatch``,
over the scenario's dt), its odometry right after, stamped with the simulated time (steps x dt);
the latest odometry is repeated at 10 Hz (a sign of life, and a repair of a lost sample: the plant
takes an odometry only once by its stamp). Without noise the closed loop through it is the
built-in plant's.

``robot_sim: mujoco``: a differential-drive base on MuJoCo (:mod:`lca_ros.mujoco.base`, the model
``robot_model``) instead: each step sets its wheels' target speeds from the command and runs its
physics over the step (lockstep: dt; real time: ``1 / robot_rate_hz``); its odometry is the
chassis' pose and twist (``robot_odom_source: truth``) or the wheels' dead reckoning
(``encoders``), and it publishes the wheels' ``sensor_msgs/JointState`` on ``/joint_states``
with each odometry. Real time, a step that begins more than half a period after its time (the
one before it ran long, or the executor was late) is an overrun: counted, the first one logged,
the count and the worst lateness in the exit line (with the physics' real-time factor). A MuJoCo
state that goes non-finite (or that MuJoCo cannot integrate) ends the process with exit code 4, the
step and the last finite pose logged.

``robot_odom_fault`` injects a sensor fault: its odometry stops that many seconds after the first
command, while it still takes commands. It logs each stop (a zero command after motion) and, at
exit, the commands it got and the largest.
"""

from __future__ import annotations

import collections
import time

import numpy as np

from ..core.plant import ProcessNoise, make_step
from ..core.robot import RobotSettings, check_robot_problem, robot_step, yaw_quaternion
from ..graph.topics import BASE_FRAME, FRAME, ROBOT, TOPICS
from ..scenarios import plant_settings
from ..scenarios.data import sim_dir
from .params import declare

__all__ = ["RobotNode"]

EXIT_NON_FINITE = 4  # lca-ros's exit code for a state that went non-finite (lca_ros.cli.common)
_PLANT_KEYS = ("plant_integrator", "plant_substeps", "mismatch")  # the integrator the robot shares with the plant


class RobotNode:
    role = ROBOT

    def __init__(self, spec, cache, node) -> None:
        self.node, p = node, spec.problem
        check_robot_problem(p)
        self.s = RobotSettings(**declare(node, self.role, RobotSettings()))
        plant = plant_settings({k: node.override(k) for k in _PLANT_KEYS if node.override(k) is not None})
        self.dt = float(p.dt) if self.s.robot_lockstep else 1.0 / self.s.robot_rate_hz
        self.x = np.asarray(p.x0, dtype=float)
        self.base = self.mujoco_base() if self.s.robot_sim == "mujoco" else None
        if self.base is None:
            self.step_fn = make_step(p, plant.plant_integrator, plant.plant_substeps, plant.mismatch) \
                if self.s.robot_lockstep else robot_step(p, self.dt, plant.plant_substeps)
            self.noise = ProcessNoise(p, False, self.s.robot_noise_std, np.random.default_rng(self.s.robot_noise_seed))
            self.step_fn(self.x, np.zeros(2))  # compile
        self.due = self.wall0 = None  # real time: when this step should begin; the wall clock at the first
        self.overruns, self.worst_late = 0, 0.0
        self.cmd = np.zeros(2)  # the command applied now
        self.queue: collections.deque = collections.deque()  # (time it applies, command, its number), real time
        self.last_cmd = self.first_cmd = None  # arrival (node clock) of the last command, of the first
        self.faulted = False
        self.steps = self.commands = 0
        self.exit_code = 0  # the process's (run_node): EXIT_NON_FINITE once the MuJoCo base's state went non-finite
        self.stop_flag = None  # run_node's (set: the spin loop ends)
        self.max_abs = [0.0, 0.0]
        self.moving = False
        self.pub = node.publisher(TOPICS["/odom"])
        self.joints_pub = node.publisher(TOPICS["/joint_states"]) if self.base is not None else None
        self.sub = node.subscription(TOPICS["/cmd_vel"], self.on_cmd)
        self.odom = self.odometry()
        node.create_timer(0.1 if self.s.robot_lockstep else self.dt, self.tick)
        sim = "kinematic" if self.base is None else (f"MuJoCo {self.base.path.name}: wheel radius "
                                                     f"{self.base.radius:g} m, track {self.base.track:g} m, odometry "
                                                     f"{self.s.robot_odom_source}")
        mode = "lockstep" if self.s.robot_lockstep else "real time"
        node.get_logger().info(f"robot at {self.x.tolist()} ({sim}; {mode}, dt {self.dt:g} s, latency "
                               f"{self.s.robot_latency:g} s, noise {self.s.robot_noise_std:g})")

    def mujoco_base(self):
        """The MuJoCo base of ``robot_sim: mujoco`` (MuJoCo loads only here)."""
        from ..mujoco.base import DiffDriveBase  # noqa: PLC0415  (MuJoCo only for a MuJoCo robot)

        s = self.s
        if s.robot_noise_std:
            raise ValueError("robot_noise_std is the kinematic robot's (robot_sim=mujoco: its physics is the error)")
        path = sim_dir() / "models" / s.robot_model if "/" not in s.robot_model else s.robot_model
        base = DiffDriveBase(path, self.x, s.robot_wheel_friction or None, s.robot_torque_limit or None)
        base.steps(self.dt)  # a whole number of its physics steps (ValueError otherwise)
        for name, value, unit in (("robot_wheel_friction", s.robot_wheel_friction, ""),
                                  ("robot_torque_limit", s.robot_torque_limit, " N m")):
            if value:
                self.node.get_logger().info(f"{name} {value:g}{unit} (the model's own value overridden)")
        self.x = self.base_state(base)
        return base

    def base_state(self, base) -> np.ndarray:
        """The MuJoCo base's state as its odometry reports it (``robot_odom_source``)."""
        return base.encoders.pose.copy() if self.s.robot_odom_source == "encoders" else base.pose()

    def now(self) -> float:
        """The node's clock in seconds (ROS time: ``/clock`` under ``use_sim_time``)."""
        return self.node.rclpy_node.get_clock().now().nanoseconds * 1e-9

    def on_cmd(self, msg) -> None:
        u = np.array([msg.linear.x, msg.angular.z], dtype=float)
        self.commands += 1
        self.max_abs = [max(self.max_abs[0], abs(u[0])), max(self.max_abs[1], abs(u[1]))]
        self.last_cmd = self.now()
        self.first_cmd = self.first_cmd or self.last_cmd
        if self.s.robot_lockstep:
            self.apply(u, self.commands)
            self.advance()
        else:
            self.queue.append((self.last_cmd + self.s.robot_latency, u, self.commands))

    def apply(self, u, number: int) -> None:
        """Command ``u`` (the ``number``-th received) from now on."""
        u = np.where(np.isfinite(u), u, 0.0)
        if number == 1:
            self.node.get_logger().info(f"first command: v {u[0]:.6g}, omega {u[1]:.6g}")
        if self.moving and not np.any(u):
            self.node.get_logger().info(f"stopped by a zero command at {self.x.tolist()} (command "
                                        f"{number})")
        self.moving = bool(np.any(u))
        self.cmd = u

    def advance(self) -> None:
        if self.base is None:
            self.x = self.noise(self.step_fn(self.x, self.cmd))
        else:
            if self.exit_code:
                return  # (its state went non-finite: it stands, and its process is ending)
            self.base.command(*self.cmd)
            try:
                self.base.step(self.dt)
            except FloatingPointError as e:
                self.node.get_logger().error(f"step {self.steps + 1}: {e}; last finite pose {self.x.tolist()}: "
                                             "stopping")
                self.exit_code = EXIT_NON_FINITE
                if self.stop_flag is not None:
                    self.stop_flag.set()
                return
            self.x = self.base_state(self.base)
        self.steps += 1
        self.odom = self.odometry()
        self.publish()

    def overrun(self, now: float) -> None:
        """Real time: count this step as an overrun if it begins more than half a period after its time."""
        if self.due is None:
            self.due, self.wall0 = now, time.monotonic()
        late = now - self.due
        if late > self.dt / 2.0:
            self.overruns += 1
            self.worst_late = max(self.worst_late, late)
            if self.overruns == 1:
                self.node.get_logger().warn(f"overrun: step {self.steps + 1} began {late:.3g} s late (its period "
                                            f"{self.dt:g} s); counting them")
            self.due = now
        self.due += self.dt

    def publish(self) -> None:
        fault = self.s.robot_odom_fault
        if fault > 0 and self.first_cmd is not None and self.now() - self.first_cmd > fault:
            if not self.faulted:
                self.faulted = True
                self.node.get_logger().warn(f"odometry fault (robot_odom_fault {fault:g} s): no more odometry")
            return
        self.pub.publish(self.odom)
        if self.joints_pub is not None:
            self.joints_pub.publish(self.joint_state())

    def tick(self) -> None:
        if self.s.robot_lockstep:
            self.publish()  # the latest again (same stamp)
            return
        now = self.now()
        self.overrun(now)
        while self.queue and self.queue[0][0] <= now:
            self.apply(*self.queue.popleft()[1:])
        timeout = self.s.robot_cmd_timeout
        if self.moving and timeout > 0 and self.last_cmd is not None and now - self.last_cmd > timeout:
            self.node.get_logger().warn(f"no command for {now - self.last_cmd:.2f} s (robot_cmd_timeout "
                                        f"{timeout:g} s): stopping")
            self.apply(np.zeros(2), self.commands)
        self.advance()

    def odometry(self):
        msg = self.pub.msg_type()
        if self.s.robot_lockstep:
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(round(self.steps * self.dt * 1e9)), 10**9)
        else:
            msg.header.stamp = self.node.rclpy_node.get_clock().now().to_msg()
        msg.header.frame_id, msg.child_frame_id = FRAME, BASE_FRAME
        pose = msg.pose.pose
        pose.position.x, pose.position.y = float(self.x[0]), float(self.x[1])
        q = yaw_quaternion(float(self.x[2]))
        pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = q
        if self.base is None:
            twist = self.cmd
        else:
            twist = self.base.twist() if self.s.robot_odom_source == "truth" else self.base.encoder_twist()
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(twist[0]), float(twist[1])
        return msg

    def joint_state(self):
        """The MuJoCo base's wheels: names, angles (rad), speeds (rad/s), motor torques (N m); the odometry's stamp."""
        msg = self.joints_pub.msg_type()
        msg.header.stamp = self.odom.header.stamp
        names, msg.position, msg.velocity, msg.effort = self.base.joint_state()
        msg.name = list(names)
        msg.position, msg.velocity, msg.effort = (list(map(float, a)) for a in (msg.position, msg.velocity, msg.effort))
        return msg

    def on_exit(self) -> None:
        where = self.x.tolist() if self.base is None or self.exit_code else self.base.pose().tolist()  # (MuJoCo: truth)
        line = (f"robot done: {self.commands} commands, {self.steps} steps, max |v| {self.max_abs[0]:.6g}, max |omega| "
                f"{self.max_abs[1]:.6g}, at {where}")
        if self.base is not None and self.s.robot_odom_source == "encoders":
            line += f"; its encoders said {self.x.tolist()}"
        if self.wall0 is not None:
            factor = self.steps * self.dt / max(time.monotonic() - self.wall0, 1e-9)
            worst = f" (worst {self.worst_late:.3g} s late)" if self.overruns else ""
            line += f"; {self.overruns} overrun(s) of the {self.dt:g} s step{worst}, real-time factor {factor:.3g}"
        self.node.get_logger().info(line)
