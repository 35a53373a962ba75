"""The plant tick's state source and command sink: the simulated plant's own model
(:class:`SimulatedLink`) or a robot it does not simulate (:class:`RobotLink`,
``plant_interface=robot``; unicycle problems). The tick itself is the plant's (``PlantNode.tick``).

The plan's law goes out as ``geometry_msgs/Twist`` on ``/cmd_vel`` (``linear.x = v``,
``angular.z = omega``, clamped to the problem's input limits: :func:`~lca_ros.core.robot.clamp_command`)
and the state comes back from ``nav_msgs/Odometry`` on ``/odom`` (read best effort, so a
sensor-data writer matches), through :class:`~lca_ros.core.robot.MeasuredLoop`. The first solve
waits for the first odometry and starts from it, as does a new goal's.

Each plant tick (every dt of the problem: the robot moves in real time; ``odom_lockstep``: at
``plant_rate_hz``): the latest odometry is the state now (``odom_lockstep``: the step waits for the
odometry that answers its command, one stamped later than the last; a repeat is only a sign of
life), then one step of the law, its Twist sent. As a nav2 controller
does towards a base, the robot gets a zero Twist when the run ends (the goal's final time reached,
a fault: a lost node, a non-finite input, stale odometry) and when the plant's process exits
(SIGINT, SIGTERM: :meth:`RobotLink.on_exit`); odometry older than ``odom_timeout`` stops the robot
and aborts the run with ``stop_reason: odom_stale`` and the reason. A goal (``goal``,
``/goal_pose``) in a frame other than the odometry's is refused with the reason: there is no tf2
on PyPI, so the plant transforms nothing.
"""

from __future__ import annotations

import numpy as np

from ..core.robot import MeasuredLoop, check_robot_problem, clamp_command, state_from_pose
from ..graph.topics import TOPICS
from .rejections import rejection_log

__all__ = ["WAIT", "RobotLink", "SimulatedLink"]

#: :meth:`RobotLink.sample`'s "no step this tick"
WAIT = object()


class SimulatedLink:
    """The simulated plant as the tick's state source and command sink: a commanded step is the
    loop's own (:meth:`~lca_ros.core.mpc.PlantLoop.tick` integrates the plant's model), so it is
    measured when it is made and there is nothing to sample in between."""

    measured_at_once = True

    def __init__(self, loop) -> None:
        self.loop = loop

    def sample(self):
        return None

    def command(self):
        return self.loop.tick()


class RobotLink:
    """See the module docstring; ``plant`` the :class:`~.plant.PlantNode`, ``prm`` its parameters."""

    def __init__(self, plant, prm: dict) -> None:
        check_robot_problem(plant.problem)
        self.plant, self.node = plant, plant.node
        self.timeout, self.lockstep = float(prm["odom_timeout"]), bool(prm["odom_lockstep"])
        self.measured = MeasuredLoop(plant.loop)
        self.box = plant.problem.input_box
        # a robot moves in real time: one step per dt (lockstep: as fast as plant_rate_hz, each awaits its odometry)
        self.period = 1.0 / float(prm["plant_rate_hz"]) if self.lockstep else float(plant.problem.dt)
        loop = plant.loop  # a re-solve's time budget at this step period (PlantLoop's is at plant_rate_hz)
        loop.deadline = float(prm["mpc_deadline"]) * int(prm["mpc_every"]) * self.period
        self.pub = self.node.publisher(TOPICS["/cmd_vel"])
        self.sub = self.node.subscription(TOPICS["/odom"], self.on_odom)
        self.x = self.frame = self.received = None  # the latest odometry's state, frame, arrival (node clock)
        self.seq = 0  # odometry messages taken (lockstep: each newer than the last, by its stamp)
        self.stamp = None  # the latest odometry's header stamp (s)
        self.sent_seq = -1  # self.seq when the last command went out
        self.stopped = None  # (stop_reason, why) once a fault stopped the robot
        self.commands = self.zero_commands = 0
        self.max_abs = [0.0, 0.0]  # the largest |v|, |omega| sent
        self._said_waiting = False

    def restart(self) -> None:
        """A new run (a serving plant's goal): no fault, no step awaiting its measurement, counts anew."""
        self.stopped = None
        self.measured.pending = None
        self.commands = self.zero_commands = 0
        self.max_abs = [0.0, 0.0]

    def now(self) -> float:
        """The node's clock in seconds (ROS time: ``/clock`` under ``use_sim_time``)."""
        return self.node.rclpy_node.get_clock().now().nanoseconds * 1e-9

    # ---- odometry ----------------------------------------------------------------------------
    def on_odom(self, msg) -> None:
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        previous = self.x[2] if self.x is not None else float(self.plant.loop.x[2])
        x = state_from_pose(p.x, p.y, q.x, q.y, q.z, q.w, previous)
        if not np.all(np.isfinite(x)):
            topic = TOPICS["/odom"].name
            rejection_log(self.plant).warn(topic, "non-finite pose", line=f"ignored odometry on {topic}: "
                                           f"non-finite pose {x.tolist()}")
            return
        stamp = msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec
        if self.lockstep and self.stamp is not None and stamp <= self.stamp:
            self.received = self.now()  # the same odometry again (a lockstep robot repeats it): alive
            return
        self.x, self.frame, self.received, self.stamp = x, str(msg.header.frame_id), self.now(), stamp
        self.seq += 1

    def ready(self) -> bool:
        """The first odometry is here (the first solve starts from it)."""
        if self.x is None:
            if not self._said_waiting:
                self._said_waiting = True
                self.node.get_logger().info(f"waiting for odometry on {TOPICS['/odom'].name}")
            return False
        self.measured.start(self.x)
        return True

    def sync(self) -> None:
        """The latest odometry as the state now (a new goal's solve starts from it), unless a step
        awaits its own."""
        if self.x is not None and self.measured.pending is None:
            self.measured.measure(self.x)

    def goal_refused(self, frame_id: str) -> str | None:
        """Why a goal in ``frame_id`` is refused (None: taken)."""
        if self.frame is None:
            return "no odometry yet"
        if str(frame_id) != self.frame:
            return (f"goal in frame {frame_id!r}, the odometry's is {self.frame!r} (no tf2: the plant transforms "
                    "nothing)")
        return None

    # ---- the closed loop: the plant's state source and command sink (PlantNode.tick) ----------------
    measured_at_once = False  # a step is measured by the odometry that answers its command

    def sample(self):
        """The state now, each tick: :data:`WAIT` (no step now: stopped, no plan yet, or, lockstep,
        the odometry that answers the last command is not here yet), else the last command's step
        measured by the latest odometry (None: none was pending; that odometry is the state now).
        Odometry older than ``odom_timeout`` stops the robot and ends the run (``odom_stale``)."""
        loop = self.plant.loop
        if self.stopped is not None or loop.plan is None or (loop.done and self.measured.pending is None):
            return WAIT  # (the last step's measurement is still to come when the loop is done)
        age = self.now() - self.received
        if age > self.timeout:
            self.abort("odom_stale", f"odometry on {TOPICS['/odom'].name} is {age:.2f} s old (odom_timeout "
                       f"{self.timeout:g} s)")
            return WAIT
        if self.measured.pending is not None:
            if self.lockstep and self.seq == self.sent_seq:
                return WAIT
            return self.measured.measure(self.x)
        self.measured.measure(self.x)
        return None

    def command(self):
        """One step of the law at the state now, its input sent as a Twist (None: no step)."""
        step = self.measured.command()
        if step is not None:
            self.send(self.measured.u)
            self.sent_seq = self.seq
        return step

    def send(self, u) -> None:
        v, w = clamp_command(u, self.box)
        msg = self.pub.msg_type()
        msg.linear.x, msg.angular.z = v, w
        self.pub.publish(msg)
        self.commands += 1
        self.zero_commands += v == 0.0 and w == 0.0
        self.max_abs = [max(self.max_abs[0], abs(v)), max(self.max_abs[1], abs(w))]

    def stop(self) -> None:
        """A zero Twist: the robot stands."""
        self.send(np.zeros(2))

    def abort(self, reason: str, why: str) -> None:
        """Stop the robot and end the run with ``stop_reason`` ``reason``."""
        self.stopped = (reason, why)
        self.node.get_logger().error(f"stopping the robot at step {self.plant.loop.t}: {why}")
        self.plant.finish()

    def annotate(self, summary: dict) -> None:
        """The summary's robot fields (and a fault's stop reason)."""
        summary["robot"] = {"commands": self.commands, "zero_commands": self.zero_commands,
                            "max_abs_command": list(self.max_abs), "odometry": self.seq, "frame": self.frame}
        if self.stopped is not None:
            summary.update(stop_reason=self.stopped[0], stop_detail=self.stopped[1], success=False)

    def on_exit(self) -> None:
        """The plant's process ends: a zero Twist, delivered to the readers that match (at most 1 s)."""
        self.stop()
        self.node.wait_acked(self.pub, 1.0)
