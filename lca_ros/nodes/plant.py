"""``/lca/plant``: the simulated plant that requests solves and executes their feedback law.

Wiring around :class:`lca_ros.core.mpc.PlantLoop` (the closed loop, the MPC schedule, the plant's
model step and noise: see there). Start-up: once the planner, tracker and dual (and the launcher
with ``wait_launcher``) have announced readiness on ``ready`` and every protocol topic is
matched, it publishes ``SolveRequest(1, x0)``. The solution of solve ``s`` (its final Reference
and Trajectory, which the dual node republishes on ``solution/*``) is adopted once both have
arrived; then one plant step per timer tick (``plant_rate_hz``), each publishing PlantState and,
at ~10 Hz, the executed Path; a re-solve the loop asks for is published as its SolveRequest; the
end publishes the JSON summary on ``plant/summary`` (valid JSON: :mod:`lca_ros.api.jsonsafe`
writes a non-finite value as ``null``).

With ``plant_interface=robot`` it simulates nothing: it drives a robot over ``/cmd_vel`` and
``/odom`` (:mod:`.robot_link`), one step per dt.

A PoseStamped on ``goal`` (or RViz's ``/goal_pose``) starts a new solve to that goal from the
current state; a goal that is not finite, outside the problem's workspace, or (without a
workspace) beyond :data:`~.protocol.MAX_GOAL_ABS` in any coordinate is logged and ignored
(:func:`~.protocol.goal_rejected`).

Serving (``serve``: a managed node, ``lca-ros launch --serve``) it requests nothing by itself: it
serves the ``Solve`` action (:mod:`.server`), each goal a solve from the goal's start (or the state
now), executed in closed loop when the goal asks; between goals the loop stands still.

Without a launcher (``wait_launcher`` false: ``ros2 launch``, ``lca-ros run``) the plant is the
one that watches the layer nodes: when one of them is lost (its DDS liveliness,
:mod:`lca_ros.graph.liveliness`) it ends its run at once, its summary's ``stop_reason``
``node_lost`` with ``lost_node`` naming it (under a launcher the launcher names it).
"""

from __future__ import annotations

from ..api import jsonsafe
from ..core.mpc import PlantLoop, SolveAsk
from ..graph.arrays import to_field
from ..graph.diagnostics import WARN, Health
from ..graph.topics import LAUNCHER, STARTER, TOPICS
from ..scenarios import plant_settings
from .params import declare
from .process import parse_ready, ready_checks
from .protocol import (
    PlantState,
    String,
    cancel_msg,
    goal_rejected,
    make_header,
    parse_reference,
    parse_trajectory,
    path_msg,
    positions,
    request_msg,
)
from .rejections import guarded, reject, rejection_log
from .robot_link import WAIT, RobotLink, SimulatedLink
from .solver import ProblemCache, drop_older

__all__ = ["PlantNode", "plant_stepper"]


def plant_stepper(problem, settings):
    """The plant's one-step map where it is not the core's (:func:`lca_ros.core.plant.make_step`): the MuJoCo
    stepper of ``plant_integrator: mujoco`` (:mod:`lca_ros.mujoco.plant`, imported only then); None otherwise.
    ValueError for a model that is missing, does not parse or does not match the problem."""
    if settings.plant_integrator != "mujoco" or settings.plant_interface != "sim":
        return None
    from ..mujoco.plant import MujocoStepper  # noqa: PLC0415  (mujoco only where the plant runs it)

    return MujocoStepper(problem, None, settings.plant_substeps, settings.mismatch)


class PlantNode:
    role = "plant"
    read_topics = {"Reference": "solution/reference", "Trajectory": "solution/trajectory",
                   "PoseStamped": "goal", "Dual": "dual"}  # for the rejection log

    def __init__(self, spec, cache: ProblemCache, node, serve: bool = False) -> None:
        self.spec, self.cache, self.node = spec, cache, node
        self.problem = spec.problem
        prm = declare(node, self.role, plant_settings())
        self.graph_id = int(prm.pop("graph_id"))
        self.exit_when_done = bool(prm["exit_when_done"])
        prm.pop("node_timeout")
        self.watched = not prm["wait_launcher"]  # no launcher: the plant acts on a lost layer node
        self.lost = None  # (node, why): the layer node whose loss ended the run
        settings = plant_settings(prm)
        self.stepper = plant_stepper(spec.problem, settings)
        for note in getattr(self.stepper, "notes", ()):  # the model file's values the plant overrides
            node.get_logger().info(f"mujoco_model {note}")
        self.loop = PlantLoop(spec.problem, settings, for_goal=lambda goal: cache.base(goal)[1], stepper=self.stepper)
        self.robot = RobotLink(self, prm) if prm["plant_interface"] == "robot" else None  # :mod:`.robot_link`
        self.link = self.robot if self.robot is not None else SimulatedLink(self.loop)  # what tick() drives
        self.path = [positions(self.problem, self.loop.x)[0]]
        self.refs, self.trajs = {}, {}  # the solutions' Reference / Trajectory arrays by (solve id, iteration)
        self.ready: set[str] = set()  # the roles that announced readiness in the plant's namespace
        self.need = {"planner", "tracker", "dual", *([LAUNCHER] if prm["wait_launcher"] else [])}
        self.pub_req = node.publisher(TOPICS["solve_request"])
        self.pub_state = node.publisher(TOPICS["plant/state"])
        self.pub_path = node.publisher(TOPICS["viz/executed_path"])
        self.pub_summary = node.publisher(TOPICS["plant/summary"])
        self.sub_ready = node.subscription(TOPICS["ready"], self.on_ready)
        self.sub_ref = node.subscription(TOPICS["solution/reference"], self.on_reference)
        self.sub_traj = node.subscription(TOPICS["solution/trajectory"], self.on_trajectory)
        self.sub_goal = node.subscription(TOPICS["goal"], self.on_goal)
        self.sub_goal_pose = node.subscription(TOPICS["/goal_pose"], self.on_goal)  # RViz's 2D Goal Pose
        self.stepping = not serve  # serving: the loop steps only while a goal executes
        self.tol = 0.0  # the solves' tolerance (0: the dual node's; serving: the executing goal's)
        self.server = None
        self._ready_checks = None  # (graph_ready: built on first use, once the server's Dual reader exists)
        if serve:
            from .server import SolveServer  # noqa: PLC0415  (rclpy.action only where it serves)

            self.server = SolveServer(self, prm)
        else:
            self.start_timer = node.create_timer(0.05, self.try_start)
        period = 1.0 / float(prm["plant_rate_hz"]) if self.robot is None else self.robot.period
        self.timer = node.create_timer(period, self.tick)
        self.path_every = max(1, round(1.0 / period / 10.0))  # the executed Path at ~10 Hz

    # ---- requests ----------------------------------------------------------------------------
    def on_ready(self, msg) -> None:
        """A node's ``"ROLE NAME"`` (with a message key only an authentic one). Serving, the plant
        then expects the node's signs of life (its watch names it lost if none comes within a lease:
        a node stopped right after it said it is ready), as the one-shot launcher does."""
        auth = self.node.authenticator
        topic = TOPICS["ready"].full(self.node.namespace)
        if auth is not None and auth.check(msg, topic) is not None:
            rejection_log(self).warn(topic, "a ready announcement not signed by this graph")
            return
        announced = parse_ready(msg.data)
        if announced is not None:
            self.ready.add(announced[0])
            if self.server is not None:
                self.server.on_ready(*announced)
                watch = getattr(self, "watch", None)
                if watch is not None and announced[0] in watch.names:
                    watch.expect(watch.names[announced[0]])

    def graph_ready(self) -> bool:
        """Every node the plant needs announced readiness and every protocol topic is matched by the
        graph's own nodes, by role, as the topic table says (:func:`~.process.ready_checks`; the
        Dual only while serving, where the plant reads it)."""
        if self._ready_checks is None:
            dual = self.server.sub_dual if self.server is not None else None
            self._ready_checks = ready_checks(self.node, STARTER, {
                "solve_request": self.pub_req, "solution/reference": self.sub_ref,
                "solution/trajectory": self.sub_traj, "dual": dual})
        return self.need <= self.ready and all(check() for check in self._ready_checks)

    def try_start(self) -> None:
        if self.graph_ready() and (self.robot is None or self.robot.ready()):
            self.start_timer.cancel()
            self.path = [positions(self.problem, self.loop.x)[0]]
            self.node.get_logger().info("solver nodes ready: requesting the first solve")
            self.request(self.loop.ask())

    def request(self, ask: SolveAsk | None) -> None:
        """Publish the loop's ``ask`` (serving: with the executing goal's ``tol``)."""
        if ask is not None:
            self.pub_req.publish(request_msg(ask.solve_id, ask.x0, self.problem.m, ask.u_init, ask.goal, ask.shift,
                                             ask.max_iterations, ask.deadline, ask.start_step, self.graph_id,
                                             self.tol, ask.margin))

    def cancel(self, solve_id: int) -> None:
        """Every layer node ends solve ``solve_id`` now (a canceled or aborted goal's)."""
        self.pub_req.publish(cancel_msg(solve_id, self.problem.m, self.graph_id))

    # ---- the solution ------------------------------------------------------------------------
    def awaited(self, msg) -> bool:
        """A solution message of the outstanding solve (others are logged, rate limited, and dropped)."""
        outstanding = self.loop.outstanding
        if outstanding is not None and int(msg.solve_id) == outstanding[0]:
            return True
        reject(self, msg, "not the outstanding solve" if outstanding else "no solve outstanding")
        return False

    @guarded
    def on_reference(self, msg) -> None:
        if self.awaited(msg):
            self.refs[(int(msg.solve_id), int(msg.iteration))] = (parse_reference(msg, self.problem)[0], msg)
            self.try_adopt()

    @guarded
    def on_trajectory(self, msg) -> None:
        if self.awaited(msg):
            self.trajs[(int(msg.solve_id), int(msg.iteration))] = (parse_trajectory(msg, self.problem), msg)
            self.try_adopt()

    def try_adopt(self) -> None:
        """Adopt the outstanding solve's solution once its Reference and Trajectory (same
        iteration) are both here; older solutions are dropped."""
        if self.loop.outstanding is None:
            return
        s = self.loop.outstanding[0]
        drop_older(self.refs, s)
        drop_older(self.trajs, s)
        k = next((k for (sid, k) in self.trajs if sid == s and (sid, k) in self.refs), None)
        if k is not None:
            (x, u, gains), traj_msg = self.trajs.pop((s, k))
            r, ref_msg = self.refs.pop((s, k))
            self.request(self.loop.adopt(x, u, gains, r))
            if self.server is not None:
                self.server.on_solution(s, ref_msg, traj_msg)

    @guarded
    def on_goal(self, msg) -> None:
        """A new goal. A flood coalesces: the latest goal wins, at most one solve is outstanding (a
        goal that came while one was is requested once it is adopted), the log is rate limited.
        Serving, a goal pose is a new goal of the executing Solve goal, if one executes (else ignored)."""
        if self.server is not None and not self.server.executing():
            rejection_log(self).warn(TOPICS["goal"].full(self.node.namespace), "no goal executes",
                                     line="ignored a goal pose: no Solve goal executes (send one to the solve action)")
            return
        p = msg.pose.position
        goal = self.loop.goal_from([p.x, p.y, p.z])
        topic = TOPICS["goal"].full(self.node.namespace)
        reason = goal_rejected(self.problem, goal)
        if reason is None and self.robot is not None:  # in the odometry's frame, from the state it reports
            reason = self.robot.goal_refused(msg.header.frame_id)
            if reason is None:
                self.robot.sync()
        if reason is not None:
            rejection_log(self).warn(topic, reason, line=f"ignored goal {goal.tolist()}: {reason}")
            return
        ask = self.loop.new_goal(goal)
        rejection_log(self).warn(topic, "new goal", line=f"new goal {goal.tolist()}: new solve from the current "
                                 f"state ({self.loop.goals_seen} goal(s) so far)")
        self.request(ask)

    # ---- the closed loop ---------------------------------------------------------------------
    def on_liveness(self, name: str, lost: bool, why: str) -> None:
        """A watched node lost (or back): without a launcher, a lost layer node ends the run; serving,
        it aborts the executing goal and the graph serves again once it is back."""
        if self.server is not None:
            self.server.on_liveness(name, lost, why)
            return
        if lost and self.watched and self.lost is None and not self.loop.done and name != self.node.full_name:
            self.lost = (name, why)
            self.node.get_logger().error(f"ending the run at step {self.loop.t}: node {name} lost ({why})")
            self.finish()

    def tick(self) -> None:
        """One plant tick, the simulated plant's and a robot's alike (:attr:`link`, the state source
        and command sink): the last step as the source measured it (published; the last one ends
        the run), the re-solve that is due, one step of the law to the sink and the re-solve it asks
        for. A simulated step is measured when it is made, so it is published at once."""
        if self.lost is not None or not self.stepping:
            return
        link = self.link
        measured = link.sample()
        if measured is WAIT:
            return
        if measured is not None:
            self.publish_step(measured)
            if measured.done:
                return
        self.request(self.loop.due())
        step = link.command()
        if step is None:
            return
        self.request(step.ask)
        if link.measured_at_once:
            self.publish_step(step)

    def positions_of(self, x):
        """The position of state ``x`` (the executed path's points)."""
        return positions(self.problem, x)[0]

    def publish_step(self, step) -> None:
        """The step's PlantState and (at ~10 Hz) the executed path; the end of the run at its last."""
        p = self.problem
        self.path.append(positions(p, step.x)[0])
        self.pub_state.publish(PlantState(
            header=make_header(), step=step.t, solve_id=step.executing, time=step.t * float(p.dt), state_dim=p.n,
            input_dim=p.m, x=to_field(step.x), u=to_field(step.u), tracking_error=step.tracking_error,
            constraint_violated=bool(step.violation > 1e-6)))
        if self.server is not None:
            self.server.on_step(step)
        if step.t % self.path_every == 0 or step.done:
            self.pub_path.publish(path_msg(self.path))
        if step.done:
            self.finish()

    def health(self):
        """What ``/diagnostics`` says of the plant (:mod:`.health`): the goal queue when it serves, the
        closed loop's step, solves and MPC overruns."""
        h = self.server.health() if self.server is not None else Health()
        loop = self.loop
        h.values.update(step=loop.t, mpc_solves=loop.solves, mpc_overruns=loop.overruns,
                        outstanding_solve=None if loop.outstanding is None else loop.outstanding[0])
        if loop.overruns:
            h.raise_to(WARN, f"{loop.overruns} MPC overrun(s)")
        return h

    def summary(self) -> dict:
        s = self.loop.summary()
        if s["non_finite"] is not None:
            s["non_finite"] = {**s["non_finite"], "node": self.node.full_name}
            if getattr(self.stepper, "warning", None):  # what MuJoCo said of the state it could not integrate
                s["non_finite"]["mujoco_warning"] = self.stepper.warning
        if self.lost is not None:
            s.update(stop_reason="node_lost", lost_node=self.lost[0], success=False)
        if self.robot is not None:
            self.robot.annotate(s)
        return s

    def on_exit(self) -> None:
        """The process ends (SIGINT, SIGTERM): the robot, if any, gets a zero Twist."""
        if self.robot is not None:
            self.robot.on_exit()

    def finish(self) -> None:
        if self.robot is not None:  # the run ends: the robot stands
            self.robot.stop()
        bad = self.loop.non_finite
        if bad is not None:
            what = "state" if bad["input_finite"] else "input"
            said = getattr(self.stepper, "warning", None)
            self.node.get_logger().error(f"closed loop stopped at step {bad['step']}: the {what} went non-finite "
                                         f"(node {self.node.full_name}{'; MuJoCo: ' + said if said else ''}); last "
                                         f"finite state {bad['last_finite_state']}")
        summary = self.summary()
        text = jsonsafe.dumps(summary)  # valid JSON: a state driven to infinity is null, not Infinity
        self.pub_summary.publish(String(data=text))
        self.node.get_logger().info(f"closed loop done: {text}")
        if self.server is not None:
            self.stepping = False
            self.server.on_run_end(summary, text)
            return
        if self.exit_when_done:  # once every reader has the summary (it is latched, but the writer goes)
            self.node.wait_acked(self.pub_summary, 5.0)
            self.node.get_logger().info("exiting (exit_when_done)")
            self.node.shutdown()
