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

``robot_odom_fault`` injects a sensor fault: its odometry stops that many seconds after the first
command, while it still takes commands. It logs each stop (a zero command after motion) and, at
exit, the commands it got and the largest.
"""

from __future__ import annotations

import collections

import numpy as np

from ..core.plant import ProcessNoise, make_step
from ..core.robot import RobotSettings, check_robot_problem, robot_step, yaw_quaternion
from ..graph.topics import BASE_FRAME, FRAME, ROBOT, TOPICS
from ..scenarios import plant_settings
from .params import declare

__all__ = ["RobotNode"]

_PLANT_KEYS = ("plant_integrator", "plant_substeps", "mismatch")  # the integrator the robot shares with the plant


class RobotNode:
    role = ROBOT

    def __init__(self, spec, cache, node) -> None:
        self.node, p = node, spec.problem
        check_robot_problem(p)
        self.s = RobotSettings(**declare(node, self.role, RobotSettings()))
        plant = plant_settings({k: node.override(k) for k in _PLANT_KEYS if node.override(k) is not None})
        self.dt = float(p.dt) if self.s.robot_lockstep else 1.0 / self.s.robot_rate_hz
        self.step_fn = make_step(p, plant.plant_integrator, plant.plant_substeps, plant.mismatch) \
            if self.s.robot_lockstep else robot_step(p, self.dt, plant.plant_substeps)
        self.noise = ProcessNoise(p, False, self.s.robot_noise_std, np.random.default_rng(self.s.robot_noise_seed))
        self.x = np.asarray(p.x0, dtype=float)
        self.step_fn(self.x, np.zeros(2))  # compile
        self.cmd = np.zeros(2)  # the command applied now
        self.queue: collections.deque = collections.deque()  # (time it applies, command, its number), real time
        self.last_cmd = self.first_cmd = None  # arrival (node clock) of the last command, of the first
        self.faulted = False
        self.steps = self.commands = 0
        self.max_abs = [0.0, 0.0]
        self.moving = False
        self.pub = node.publisher(TOPICS["/odom"])
        self.sub = node.subscription(TOPICS["/cmd_vel"], self.on_cmd)
        self.odom = self.odometry()
        node.create_timer(0.1 if self.s.robot_lockstep else self.dt, self.tick)
        node.get_logger().info(f"robot at {self.x.tolist()} ({'lockstep' if self.s.robot_lockstep else 'real time'}"
                               f", dt {self.dt:g} s, latency {self.s.robot_latency:g} s, "
                               f"noise {self.s.robot_noise_std:g})")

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
        self.x = self.noise(self.step_fn(self.x, self.cmd))
        self.steps += 1
        self.odom = self.odometry()
        self.publish()

    def publish(self) -> None:
        fault = self.s.robot_odom_fault
        if fault > 0 and self.first_cmd is not None and self.now() - self.first_cmd > fault:
            if not self.faulted:
                self.faulted = True
                self.node.get_logger().warn(f"odometry fault (robot_odom_fault {fault:g} s): no more odometry")
            return
        self.pub.publish(self.odom)

    def tick(self) -> None:
        if self.s.robot_lockstep:
            self.publish()  # the latest again (same stamp)
            return
        now = self.now()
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
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(self.cmd[0]), float(self.cmd[1])
        return msg

    def on_exit(self) -> None:
        self.node.get_logger().info(f"robot done: {self.commands} commands, {self.steps} steps, max |v| "
                                    f"{self.max_abs[0]:.6g}, max |omega| {self.max_abs[1]:.6g}, at {self.x.tolist()}")
