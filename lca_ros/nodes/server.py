"""``solve``: the serving plant's ``lca_msgs/action/Solve`` server, its ``server_info`` and its health.

Wiring around the plant (:class:`~.plant.PlantNode`) and the goal policy (:class:`~.goals.GoalQueue`,
pure). A goal's life:

1. **goal callback**: a malformed goal (:func:`~.goals.check_goal`) or one the server cannot take
   now (not serving, the queue full: :meth:`~.goals.GoalQueue.refusal`) is rejected, its reason
   logged and published on ``solve_rejected`` (the goal response has no field for it);
2. **accepted**: it starts at once or waits in the queue (FIFO);
3. **executing** (:meth:`SolveServer.start`; nothing waits in a callback and no coroutine waits
   either, :func:`mark_executing`: the node's executor keeps asserting liveliness): the plant
   restarts its loop from the goal's ``x0`` (empty: the state now, the robot's odometry), sends
   ``SolveRequest`` (the goal's ``max_iters``, ``tol`` and what is left of its deadline) and, when
   the goal asks, executes the solution in closed loop (MPC re-solves included) until the run
   ends; feedback at most every :data:`FEEDBACK_PERIOD_S` and once per ADMM iteration (or plant step);
4. **result** (:meth:`SolveServer.answer`, the action's execute callback, once the goal has ended):
   the first solve's final Reference, Trajectory and Dual, its residual history, the closed loop's
   summary; signed under the graph's key (``signature``).

Cancel stops the executing goal's solve within one ADMM iteration (``SolveRequest(cancel)`` to every
layer node) or its execution within one plant step (a zero Twist to a robot), and drops a waiting
one. The graph serves while every node is active and ready (the plant's own lifecycle state, the
layer nodes' from their ``transition_event`` and ``get_state``, and no node lost); otherwise the
executing and waiting goals are aborted with the reason (``inactive``, ``layer_inactive:<node>``,
``node_lost:<node>``) and new ones rejected with it.
"""

from __future__ import annotations

import json
import socket
import time
from dataclasses import dataclass, field

import numpy as np
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future

from ..api.spec import server_settings, settings_hash
from ..graph.diagnostics import ERROR, WARN, Health
from ..graph.msgs import message_class
from ..graph.topics import NODES, TOPICS
from .goals import GoalQueue, check_goal
from .protocol import String, parse_trajectory

__all__ = ["FEEDBACK_PERIOD_S", "GoalRun", "SolveServer", "goal_digest", "result_scope"]

FEEDBACK_PERIOD_S = 0.02
LAYERS = tuple(r for r in NODES if r != "plant")


def goal_digest(goal) -> str:
    """A digest of a ``Solve`` goal's fields (``solve_rejected`` names the goal it answers by it)."""
    d = goal.deadline
    text = repr([list(map(float, goal.x0)), list(map(float, goal.goal)), int(goal.max_iters), float(goal.tol),
                 int(d.sec), int(d.nanosec), bool(goal.execute)])
    import hashlib  # noqa: PLC0415  (only for a rejected goal)

    return hashlib.sha256(text.encode()).hexdigest()[:16]


def result_scope(namespace: str) -> str:
    """What a result's signature is bound to: the action's full name (a result of another graph's does not verify)."""
    return f"{namespace.rstrip('/')}/solve#result"


@dataclass
class GoalRun:
    """One accepted goal and what it has produced so far."""

    goal_id: bytes
    handle: object
    x0: np.ndarray | None
    goal: np.ndarray | None
    max_iters: int
    tol: float
    deadline_s: float
    execute: bool
    accepted_at: float
    future: Future = field(default_factory=Future)
    solve_id: int | None = None
    t_request: float = 0.0
    t_final: float = 0.0
    duals: dict = field(default_factory=dict)  # the first solve's Dual of each iteration (the first received)
    final: object = None  # its last Dual
    solution: tuple | None = None  # its (Reference, Trajectory) as on solution/*
    closed_loop: str = ""  # the closed loop's JSON summary (execute)
    run_ended: bool = False
    outcome: str | None = None  # succeeded, aborted, canceled
    detail: str = ""
    cancel_requested: bool = False
    step: int = 0
    tracking_error: float = 0.0
    sent: tuple = (-1, -1, 0.0)  # (iteration, step, time) of the last feedback

    def end(self, outcome: str, detail: str = "") -> None:
        if self.outcome is None:
            self.outcome, self.detail = outcome, detail
            self.future.set_result(outcome)


def mark_executing(handle) -> None:
    """Goal ``handle`` ACCEPTED -> EXECUTING (its status published) without scheduling the execute
    callback, which :meth:`SolveServer.start` schedules once the goal has ended. A coroutine that
    awaited the solve instead (rclpy's pattern) costs a whole core while it waits: rclpy 7.1.6's
    EventsExecutor runs a Task blocked on a Future again and again (measured: 2.0 s of CPU over 2.0 s
    of waiting), and that core was the layer nodes' (a serving goal's ADMM iteration took 4.2 ms
    against the one-shot graph's 3.0). This is the state change ``ServerGoalHandle.execute`` makes
    before it schedules the callback (rclpy's private ``_update_state``; Jazzy's rclpy is pinned by
    the wheels)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy  # noqa: PLC0415  (rclpy's goal events)

    if not handle.is_cancel_requested:
        handle._update_state(_rclpy.GoalEvent.EXECUTE)


class SolveServer:
    """The plant's action server (see the module docstring); ``plant`` the :class:`~.plant.PlantNode`."""

    def __init__(self, plant, prm: dict) -> None:
        from lca_msgs.action import Solve  # noqa: PLC0415  (generated with the messages)

        self.plant, self.node = plant, plant.node
        self.Solve = Solve
        self.queue = GoalQueue()
        self.runs: dict[bytes, GoalRun] = {}
        self.active = False  # the plant's own lifecycle state
        self.mpc = bool(prm["mpc"])  # an executed goal re-solves (server_info says so: the studies check it)
        self.layer_state: dict[str, str] = {}  # layer node name -> its lifecycle state label
        self.lost: dict[str, str] = {}  # node -> why, while lost
        self.names: dict[str, str] = {}  # layer role -> node name (announced on ready)
        self.clients: dict[str, object] = {}
        self.rejected = 0
        self.completed = 0
        self.last: dict = {}  # the last finished goal's figures (diagnostics)
        node = self.node
        self.action = ActionServer(node.rclpy_node, Solve, "solve", self.answer, goal_callback=self.on_goal_request,
                                   handle_accepted_callback=self.on_accepted, cancel_callback=self.on_cancel)
        self.pub_rejected = node.publisher(TOPICS["solve_rejected"])
        self.pub_info = node.publisher(TOPICS["server_info"])
        self.sub_dual = node.subscription(TOPICS["dual"], self.on_dual)
        self.info = self.server_info()
        self.publish_info()
        self.timer = node.create_timer(FEEDBACK_PERIOD_S, self.update)
        self.state_timer = node.create_timer(1.0, self.poll_states)

    # ---- what the server is -------------------------------------------------------------------
    def server_info(self) -> dict:
        """The latched ``server_info``: what a client checks its problem against."""
        p, cache = self.plant.problem, self.plant.cache
        settings = server_settings(cache.target, cache.overrides, self.plant.spec.options)
        return {"scenario": cache.target, "settings_hash": settings_hash(settings), "settings": settings,
                "host": socket.gethostname(), "namespace": self.node.namespace, "node": self.node.full_name,
                "action": f"{self.node.namespace.rstrip('/')}/solve", "state_dim": p.n, "input_dim": p.m,
                "horizon": p.N, "goal_dim": len(p.goal_index), "queue_limit": self.queue.limit,
                "robot": self.plant.robot is not None, "mpc": self.mpc, "authenticated": self.node.tag_key is not None}

    def publish_info(self) -> None:
        """``server_info``, latched, with whether the graph serves now (``serving``: ``yes`` or the reason)."""
        self.info["serving"] = self.queue.why_not or "yes"
        self.pub_info.publish(String(data=json.dumps(self.info, sort_keys=True)))

    def executing(self) -> bool:
        run = self.current()
        return run is not None and run.execute and run.solution is not None and not run.run_ended

    def current(self) -> GoalRun | None:
        return self.runs.get(self.queue.executing)

    # ---- lifecycle and health -------------------------------------------------------------------
    def set_active(self, active: bool) -> None:
        self.active = bool(active)
        self.update_serving()

    def on_ready(self, role: str, name: str) -> None:
        """A layer node announced itself: follow its lifecycle state (events, and get_state once)."""
        if role not in LAYERS or self.names.get(role) == name:
            return
        self.names[role] = name
        TransitionEvent = message_class("lifecycle_msgs/msg/TransitionEvent")
        self.node.create_subscription(TransitionEvent, f"{name}/transition_event",
                                      lambda m, name=name: self.on_transition(name, m.goal_state.label))
        GetState = message_class("lifecycle_msgs/srv/GetState")
        self.clients[name] = self.node.rclpy_node.create_client(GetState, f"{name}/get_state")
        self.query_state(name)

    def query_state(self, name: str) -> None:
        client = self.clients[name]
        if not client.service_is_ready():
            return
        future = client.call_async(client.srv_type.Request())
        future.add_done_callback(lambda f, name=name: f.result() is not None and self.layer_state.get(name) is None
                                 and self.on_transition(name, f.result().current_state.label))

    def poll_states(self) -> None:
        """Once a second: the layer states not known yet, and whether the graph serves (the events
        say most changes at once; the protocol topics' matching has no event)."""
        for name in self.clients:
            if name not in self.layer_state:
                self.query_state(name)
        self.update_serving()

    def on_transition(self, name: str, label: str) -> None:
        self.layer_state[name] = label
        self.update_serving()

    def on_liveness(self, name: str, lost: bool, why: str) -> None:
        if lost:
            self.lost[name] = why
        else:
            self.lost.pop(name, None)
        self.update_serving()

    def why_not_serving(self) -> str | None:
        if not self.active:
            return "inactive"
        for role in LAYERS:
            name = self.names.get(role)
            if name is None:
                return f"not_ready: the {role} has not announced itself"
            if self.layer_state.get(name, "unknown") != "active":
                return f"layer_inactive:{name}"
        if self.lost:
            return f"node_lost:{next(iter(self.lost))}"
        if not self.plant.graph_ready():
            return "not_ready: the protocol topics are not all matched"
        return None

    def update_serving(self) -> None:
        why = self.why_not_serving()
        if why == self.queue.why_not:
            return
        if why is None:
            self.queue.serve()
            self.node.get_logger().info(f"serving {self.info['action']} ({self.info['scenario']})")
            self.publish_info()
            return
        was_serving, executing = self.queue.why_not is None, self.queue.executing
        aborted = self.queue.stop_serving(why)
        if was_serving:
            self.node.get_logger().warn(f"not serving: {why}")
        self.publish_info()
        for goal_id in aborted:
            run = self.runs[goal_id]
            if goal_id == executing:
                self.stop(run, "aborted", why)
            else:  # waiting: never executed, its result delivered now
                run.end("aborted", why)
                run.handle.execute()

    def health(self) -> Health:
        h = Health(values={"state": self.node.lifecycle_state, "serving": self.queue.why_not or "yes",
                           "queue_length": len(self.queue), "goals_completed": self.completed,
                           "goals_rejected": self.rejected, **self.last})
        if self.queue.why_not is not None:
            lost = self.queue.why_not.startswith("node_lost:")
            h.raise_to(ERROR if lost else WARN, f"not serving: {self.queue.why_not}")
        return h

    # ---- goals -----------------------------------------------------------------------------------
    def on_goal_request(self, goal) -> GoalResponse:
        d = goal.deadline
        deadline_s = d.sec + 1e-9 * d.nanosec
        why = check_goal(self.plant.problem, goal.x0, goal.goal, goal.max_iters, goal.tol, deadline_s,
                         robot=self.plant.robot is not None)
        if why is None and self.plant.robot is not None and self.plant.robot.x is None:
            why = "no odometry yet: the robot's goal starts from its odometry"
        why = why or self.queue.refusal()
        if why is None:
            return GoalResponse.ACCEPT
        self.rejected += 1
        self.node.get_logger().warn(f"rejected a Solve goal: {why}")
        self.pub_rejected.publish(String(data=json.dumps({"goal": goal_digest(goal), "reason": why})))
        return GoalResponse.REJECT

    def on_accepted(self, handle) -> None:
        g = handle.request
        d = g.deadline
        run = GoalRun(bytes(handle.goal_id.uuid), handle, np.asarray(g.x0, dtype=float) if len(g.x0) else None,
                      np.asarray(g.goal, dtype=float) if len(g.goal) else None, int(g.max_iters), float(g.tol),
                      d.sec + 1e-9 * d.nanosec, bool(g.execute), time.monotonic())
        self.runs[run.goal_id] = run
        decision = self.queue.submit(run.goal_id)
        if decision.action == "start":
            self.start(run)
        elif decision.action == "reject":  # the graph stopped serving since the goal callback
            run.end("aborted", decision.reason)
            handle.execute()

    def on_cancel(self, handle) -> CancelResponse:
        run = self.runs.get(bytes(handle.goal_id.uuid))
        if run is None or run.outcome is not None:
            return CancelResponse.REJECT
        run.cancel_requested = True
        decision = self.queue.cancel(run.goal_id)
        if decision.action == "cancel_now":
            self.stop(run, "canceled", "canceled by a client")
        else:  # waiting: out of the queue, its result delivered now
            run.end("canceled", "canceled by a client before it started")
            handle.execute()
        return CancelResponse.ACCEPT

    def stop(self, run: GoalRun, outcome: str, why: str) -> None:
        """Stop the executing goal's solve (every layer node ends it now) and execution (a robot stands)."""
        loop = self.plant.loop
        if loop.outstanding is not None:
            self.plant.cancel(loop.outstanding[0])
            loop.outstanding = loop.waiting = None
        if self.plant.stepping and self.plant.robot is not None:
            self.plant.robot.stop()
        self.plant.stepping = False
        run.end(outcome, why)

    def start(self, run: GoalRun) -> None:
        """Goal ``run``'s turn: EXECUTING, its solve begun; its answer goes out when it ends."""
        mark_executing(run.handle)
        run.future.add_done_callback(lambda _: self.action.notify_execute(run.handle, None))
        self.begin(run)

    def answer(self, handle):
        """The action's execute callback, called once the goal has ended (never while it runs: see
        :func:`mark_executing`): its final state and result; the next goal's turn."""
        run = self.runs[bytes(handle.goal_id.uuid)]
        if run.outcome == "canceled" and handle.is_cancel_requested:
            handle.canceled()
        elif run.outcome == "succeeded":
            handle.succeed()
        else:
            handle.abort()
        result = self.result(run)
        self.completed += 1
        solved = run.final is not None or bool(run.duals)
        self.last = {"last_goal": run.outcome, "last_stop_reason": result.stop_reason,
                     "last_iterations": result.iterations if solved else None,
                     "last_primal_residual": result.dual.primal_residual if solved else None,
                     "last_dual_residual": result.dual.dual_residual if solved else None}
        del self.runs[run.goal_id]
        nxt = self.queue.finish(run.goal_id)
        if nxt is not None:
            self.start(self.runs[nxt])
        return result

    def begin(self, run: GoalRun) -> None:
        plant, loop = self.plant, self.plant.loop
        left = 0.0
        if run.deadline_s > 0:
            left = run.deadline_s - (time.monotonic() - run.accepted_at)
            if left <= 0:
                run.end("aborted", f"deadline: {run.deadline_s:g} s passed while the goal waited")
                return
        robot = plant.robot
        if robot is not None:
            robot.restart()
            x0 = robot.x
            robot.measured.start(x0)
        else:
            x0 = loop.x if run.x0 is None else run.x0
        loop.restart(x0, run.goal)
        plant.path = [plant.positions_of(loop.x)]
        ask = loop.ask(max_iterations=run.max_iters, deadline=left)
        run.solve_id, run.t_request = ask.solve_id, time.monotonic()
        plant.tol = run.tol  # this goal's solves, its MPC re-solves too
        plant.request(ask)

    # ---- what the graph says ---------------------------------------------------------------------
    def on_dual(self, msg) -> None:
        run = self.current()
        if run is None or run.outcome is not None or int(msg.solve_id) != run.solve_id:
            return
        run.duals.setdefault(int(msg.iteration), msg)
        if (msg.converged or msg.finished) and run.final is None:
            run.final, run.t_final = msg, time.monotonic()
            self.maybe_done(run)

    def on_solution(self, solve_id: int, ref_msg, traj_msg) -> None:
        """The plant adopted solve ``solve_id``'s solution (its Reference and Trajectory)."""
        run = self.current()
        if run is None or run.outcome is not None or solve_id != run.solve_id or run.solution is not None:
            return
        run.solution = (ref_msg, traj_msg)
        if run.execute:
            self.plant.stepping = True
        self.maybe_done(run)

    def on_step(self, step) -> None:
        run = self.current()
        if run is not None:
            run.step, run.tracking_error = int(step.t), float(step.tracking_error)

    def on_run_end(self, summary: dict, text: str) -> None:
        run = self.current()
        if run is None or run.outcome is not None:
            return
        run.closed_loop, run.run_ended = text, True
        if summary.get("stop_reason") not in ("finished", None):
            detail = summary.get("stop_detail") or summary.get("lost_node") or ""
            self.stop(run, "aborted", f"closed loop: {summary['stop_reason']}{': ' + detail if detail else ''}")
            return
        self.maybe_done(run)

    def maybe_done(self, run: GoalRun) -> None:
        if run.final is not None and run.solution is not None and (not run.execute or run.run_ended):
            run.end("succeeded")

    def update(self) -> None:
        """Every :data:`FEEDBACK_PERIOD_S`: the executing goal's feedback, if there is news."""
        run = self.current()
        if run is None or run.outcome is not None or run.solve_id is None:
            return
        latest = max(run.duals, default=None)
        if (latest, run.step) == run.sent[:2] or (latest is None and not self.executing()):
            return  # nothing new (no feedback before the solve's first Dual)
        fb = self.Solve.Feedback(executing=run.solution is not None and run.execute, step=run.step,
                                 tracking_error=run.tracking_error)
        if latest is not None:
            d = run.duals[latest]
            fb.iteration, fb.primal_residual, fb.dual_residual = int(d.iteration), d.primal_residual, d.dual_residual
            fb.rho, fb.oracle_calls = d.rho, int(d.oracle_calls)
        run.handle.publish_feedback(fb)
        run.sent = (latest, run.step, time.monotonic())

    # ---- the answer ------------------------------------------------------------------------------
    def result(self, run: GoalRun):
        """The goal's answer: what its solve did (a canceled or aborted one: its iterations so far,
        the latest Dual's duals and residuals; no trajectory unless its solution had come)."""
        R = self.Solve.Result()
        R.detail = run.detail
        last = run.final if run.final is not None else run.duals.get(max(run.duals, default=-1))
        if last is not None:
            d = last
            R.dual = d
            R.converged, R.iterations, R.oracle_calls = bool(d.converged), int(d.iteration), int(d.oracle_calls)
            R.solve_time = (run.t_final or time.monotonic()) - run.t_request
            duals = [run.duals[k] for k in sorted(run.duals) if k <= d.iteration]
            R.primal_residual_history = [m.primal_residual for m in duals[1:]]
            R.dual_residual_history = [m.dual_residual for m in duals[1:]]
            R.rho_history = [m.rho for m in duals[:-1]]
            R.tracker_iterations_history = [int(m.tracker_iterations) for m in duals[1:]]
        if run.solution is not None:
            R.reference, R.trajectory = run.solution
            x, u, _ = parse_trajectory(R.trajectory, self.plant.problem)
            R.cost = float(self.plant.cache.for_request(x[0], run.goal)[1].cost(x, u))
        R.closed_loop = run.closed_loop
        R.stop_reason = {"canceled": "canceled", "aborted": "aborted"}.get(
            run.outcome, run.final.stop_reason if run.final is not None else "aborted")
        R.signature = self.node.tag(R, result_scope(self.node.namespace))
        return R
