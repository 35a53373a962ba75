"""A client of serving graphs (``lca-ros launch SCENARIO --serve``), for scripts and other nodes.

::

    from lca_ros.client import GraphClient

    with GraphClient("/lca") as client:            # a node of its own, spun while it waits
        info = client.server_info()                # the server's scenario, settings, host (signed)
        answer = client.solve([0.0, 0.0, 0.0], on_feedback=lambda fb: print(fb.iteration))
        print(answer.status, answer.result.iterations, answer.verified)

``GraphClient(namespace, node=my_node)`` uses an rclpy node of the caller's instead (created by the
caller and spun by the caller's executor in another thread; the client then only waits on its
futures). Every wait has a timeout: a goal whose server leaves the graph mid-goal raises
:class:`ServerLost` (rclpy's action futures never complete then), no server within
``server_timeout`` raises :class:`NoServer`, a rejected goal :class:`GoalRejected` with the server's
reason. A result is checked against its signature where ``LCA_ROS_KEY_FILE`` names the graph's key
(``verified`` True or False) and is ``None`` (unverified) without one.
"""

from __future__ import annotations

import json
import os
import secrets
import time
from dataclasses import dataclass

import numpy as np

from ..graph.auth import TAG_SEP, Authenticator, key_from_env
from ..graph.msgs import message_class
from ..graph.node import RosNode
from ..graph.qos import to_rclpy
from ..graph.topics import NAMESPACE, TOPICS, full_name

__all__ = ["IN_FLIGHT", "ClientError", "FleetError", "GoalRejected", "GraphAnswer", "GraphClient", "NoServer",
           "ServerLost", "discover", "solve_all"]


#: Goals a client of :func:`solve_all` keeps in flight to one server (its queue takes 8 behind the executing one).
IN_FLIGHT = 4


class ClientError(RuntimeError):
    """A client's failure: ``code`` the CLI's exit code (1: the graph; 2: the request)."""

    code = 1


class NoServer(ClientError):
    """No serving graph answered within the timeout."""


class ServerLost(ClientError):
    """The server left the graph while a goal was under way."""


class GoalRejected(ClientError):
    """The server rejected the goal; ``reason`` is its reason (None if it did not say)."""

    code = 2

    def __init__(self, message: str, reason: str | None = None) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass
class GraphAnswer:
    """A goal's answer: ``status`` (``succeeded``, ``aborted``, ``canceled``), the server's
    ``stop_reason`` and ``detail``, ``result`` (a :class:`~lca_ros.core.result.SolveResult`, None when
    no solve finished), ``closed_loop`` (the executed run's summary, None without execution),
    ``verified`` (the signature: True, False, or None without a key) and the raw ``message``."""

    status: str
    stop_reason: str
    detail: str
    result: object
    closed_loop: dict | None
    verified: bool | None
    message: object


_STATUS = {4: "succeeded", 5: "canceled", 6: "aborted"}  # action_msgs/GoalStatus
#: The reasons of a graph that does not serve (lca_ros.nodes.server): a fan-out sends its goals elsewhere.
NOT_SERVING = ("inactive", "layer_inactive:", "node_lost:", "not_ready", "unconfigured")
#: A server whose action has been gone from the graph this long is lost (a goal's wait ends).
LOST_AFTER_S = 2.0


def _bare(text: str) -> str:
    """A signed String's data without its tag (what a reader without the key sees)."""
    return text.rpartition(TAG_SEP)[0] if TAG_SEP in text else text


class GraphClient:
    """A client of the serving graph in ``namespace`` (see the module docstring)."""

    def __init__(self, namespace: str = NAMESPACE, node=None, server_timeout: float = 10.0) -> None:
        from lca_msgs.action import Solve  # noqa: PLC0415  (generated with the messages)
        from rclpy.action import ActionClient  # noqa: PLC0415  (rclpy only where a client runs)

        self.namespace, self.server_timeout = namespace, float(server_timeout)
        self.Solve = Solve
        self.key = key_from_env()
        self._own = node is None
        if self._own:
            self._node = RosNode(f"/lca_client_{os.getpid()}_{secrets.token_hex(3)}")
            rclpy_node = self._node.rclpy_node
        else:
            self._node, rclpy_node = None, getattr(node, "rclpy_node", node)
        self.action = ActionClient(rclpy_node, Solve, full_name("solve", namespace))
        string = message_class("std_msgs/msg/String")
        self._info = None
        self.refused: dict[str, str] = {}  # topic -> why its last sample was refused (with the key: not the graph's)
        self._absent_since = None
        self._rejections: dict[str, str] = {}
        info, rej = TOPICS["server_info"], TOPICS["solve_rejected"]
        self._subs = [
            rclpy_node.create_subscription(string, full_name(info.name, namespace), self._on_info,
                                           to_rclpy(info.reader)),
            rclpy_node.create_subscription(string, full_name(rej.name, namespace), self._on_rejected,
                                           to_rclpy(rej.reader)),
        ]

    # ---- plumbing ------------------------------------------------------------------------------
    def __enter__(self) -> "GraphClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._own and self._node is not None:
            self.action.destroy()
            self._node.shutdown()
            self._node = None

    def spin(self, period: float = 0.02) -> None:
        """Run the client's own node for ``period`` s (a caller's node: just wait; its executor runs it)."""
        if self._own:
            self._node.spin_once(period)
        else:
            time.sleep(period)

    def check_server(self, what: str) -> None:
        """ServerLost once the action server has been absent from the graph for :data:`LOST_AFTER_S`."""
        now = time.monotonic()
        if self.action.server_is_ready():
            self._absent_since = None
        elif self._absent_since is None:
            self._absent_since = now
        elif now - self._absent_since > LOST_AFTER_S:
            raise ServerLost(f"the server {full_name('solve', self.namespace)} left the graph {what}")

    def _wait(self, done, timeout: float | None, what: str, server_check: bool = False):
        """Spin until ``done()``; NoServer / ServerLost after ``timeout`` or when the server left."""
        t0 = time.monotonic()
        self._absent_since = None
        while not done():
            now = time.monotonic()
            if server_check:
                self.check_server(what)
            if timeout is not None and now - t0 > timeout:
                raise (ServerLost if server_check else NoServer)(
                    f"no answer from {full_name('solve', self.namespace)} {what} within {timeout:g} s")
            self.spin()

    def _authentic(self, msg, topic: str) -> str | None:
        """``msg``'s data if it may be taken: with the key, only a sample the graph signed (else None,
        and the reason kept in ``refused``); without it, any sample, its tag (if any) stripped."""
        if self.key is None:
            return _bare(msg.data)
        why = Authenticator(self.key).check(msg, full_name(topic, self.namespace))
        if why is not None:
            self.refused[topic] = why
            return None
        return msg.data

    def _on_info(self, msg) -> None:
        data = self._authentic(msg, TOPICS["server_info"].name)
        try:
            self._info = None if data is None else {**json.loads(data), "verified": self.key is not None}
        except ValueError:
            pass

    def _on_rejected(self, msg) -> None:
        data = self._authentic(msg, TOPICS["solve_rejected"].name)
        try:
            d = json.loads(data)
            self._rejections[str(d["goal"])] = str(d["reason"])
        except (ValueError, KeyError, TypeError):
            pass

    # ---- the server ----------------------------------------------------------------------------
    def wait_for_server(self, timeout: float | None = None) -> None:
        """Until the Solve action server is there (NoServer after ``timeout``, default ``server_timeout``)."""
        timeout = self.server_timeout if timeout is None else timeout
        self._wait(self.action.server_is_ready, timeout, "(its Solve action)")

    def server_info(self, timeout: float | None = None) -> dict:
        """The server's latched ``server_info`` (scenario, settings, settings_hash, host, ...)."""
        timeout = self.server_timeout if timeout is None else timeout
        what = "(its server_info" + (f"; refused: {self.refused['server_info']})" if "server_info" in self.refused
                                     else ")")
        self._wait(lambda: self._info is not None, timeout, what)
        return dict(self._info)

    def wait_until_serving(self, timeout: float | None = None) -> dict:
        """Until the server says it serves (its latched ``server_info``: every node active and
        ready); its info. NoServer after ``timeout`` (default ``server_timeout``), with its reason."""
        timeout = self.server_timeout if timeout is None else timeout
        t0 = time.monotonic()
        info = self.server_info(timeout)
        while info.get("serving") != "yes":
            if time.monotonic() - t0 > timeout:
                raise NoServer(f"{full_name('solve', self.namespace)} does not serve within {timeout:g} s: "
                               f"{info.get('serving')}")
            self.spin(0.05)
            info = dict(self._info)
        self.wait_for_server(max(1.0, timeout - (time.monotonic() - t0)))
        return info

    # ---- goals ---------------------------------------------------------------------------------
    def goal(self, x0=None, goal=None, execute: bool = False, max_iters: int = 0, tol: float = 0.0,
             deadline: float | None = None):
        """The ``Solve.Goal`` of these values (``deadline`` in seconds from acceptance; None: none)."""
        g = self.Solve.Goal()
        g.x0 = [] if x0 is None else [float(v) for v in np.ravel(x0)]
        g.goal = [] if goal is None else [float(v) for v in np.ravel(goal)]
        g.execute, g.max_iters, g.tol = bool(execute), int(max_iters), float(tol)
        if deadline:
            g.deadline.sec = int(deadline)
            g.deadline.nanosec = int(round((float(deadline) - int(deadline)) * 1e9))
        return g

    def send(self, goal, on_feedback=None, timeout: float | None = None):
        """Send ``goal`` (a ``Solve.Goal``); the accepted goal's handle. GoalRejected with the reason."""
        from ..nodes.server import goal_digest  # noqa: PLC0415  (the server's digest of a goal)

        self.wait_for_server(timeout)
        cb = None if on_feedback is None else (lambda m: on_feedback(m.feedback))
        future = self.action.send_goal_async(goal, feedback_callback=cb)
        self._wait(future.done, self.server_timeout if timeout is None else timeout, "to the goal",
                   server_check=True)
        handle = future.result()
        if not handle.accepted:
            digest = goal_digest(goal)
            deadline = time.monotonic() + 1.0
            while digest not in self._rejections and time.monotonic() < deadline:
                self.spin()
            reason = self._rejections.get(digest)
            raise GoalRejected(f"{full_name('solve', self.namespace)} rejected the goal: {reason or 'no reason given'}",
                               reason)
        return handle

    def result(self, handle, problem=None, timeout: float | None = None) -> GraphAnswer:
        """Wait for the answer of goal ``handle`` (ServerLost when its server leaves; after
        ``timeout`` s, default none)."""
        future = handle.get_result_async()
        self._wait(future.done, timeout, "while the goal was under way", server_check=True)
        return self.answer(future.result().status, future.result().result, problem)

    def cancel(self, handle, timeout: float = 5.0) -> None:
        """Cancel goal ``handle`` (its result then says ``canceled``)."""
        future = handle.cancel_goal_async()
        self._wait(future.done, timeout, "to the cancel request", server_check=True)

    def solve(self, x0=None, goal=None, execute: bool = False, on_feedback=None, max_iters: int = 0,
              tol: float = 0.0, deadline: float | None = None, problem=None,
              timeout: float | None = None) -> GraphAnswer:
        """One goal, start to answer: from ``x0`` (None: the plant's state now) to ``goal`` (its
        coordinates; None: the scenario's), executed in closed loop when ``execute``; ``problem``
        (the scenario's :class:`~lca_ros.core.problem.Problem`) turns the answer into a
        :class:`~lca_ros.core.result.SolveResult`."""
        handle = self.send(self.goal(x0, goal, execute, max_iters, tol, deadline), on_feedback, timeout)
        return self.result(handle, problem, timeout)

    def answer(self, status: int, msg, problem=None) -> GraphAnswer:
        """A result message as a :class:`GraphAnswer`."""
        from ..nodes.protocol import parse_solve_result  # noqa: PLC0415  (messages -> arrays)
        from ..nodes.server import result_scope  # noqa: PLC0415  (what a signature is bound to)

        verified = None
        if self.key is not None:
            signature, msg.signature = msg.signature, ""
            verified = bool(signature) and Authenticator(self.key).tag(msg, result_scope(self.namespace)) == signature
            msg.signature = signature
        result = None
        if problem is not None and len(msg.trajectory.x) and len(msg.dual.v):
            result = parse_solve_result(msg, problem)
        closed = json.loads(msg.closed_loop) if msg.closed_loop else None
        return GraphAnswer(_STATUS.get(int(status), str(status)), msg.stop_reason, msg.detail, result, closed,
                           verified, msg)


def discover(wait: float = 3.0, key: bytes | None = None) -> list[dict]:
    """The serving graphs on the domain, as ``ros2 action list`` would show their ``solve`` actions:
    one entry per latched ``server_info`` found within ``wait`` s (and discovery settled), with
    ``namespace``, ``scenario``, ``settings_hash``, ``host``, ``serving``, and from ``/diagnostics``
    the plant's ``health`` (OK / WARN / ERROR and its message) and ``queue_length``; with ``key``
    only the graphs whose ``server_info`` that key signed (``verified``)."""
    from ..graph.introspect import _discover  # noqa: PLC0415  (the settled graph, as topic list waits for it)

    node = RosNode(f"/lca_graphs_{os.getpid()}_{secrets.token_hex(3)}")
    try:
        suffix = "/" + TOPICS["server_info"].name
        topics = [t for t, types in _discover(node, wait).items()
                  if t.endswith(suffix) and "std_msgs/msg/String" in types]
        string, infos, health = message_class("std_msgs/msg/String"), {}, {}
        auth = Authenticator(key) if key is not None else None

        def take(topic, msg):
            if auth is not None and auth.check(msg, topic) is not None:
                return
            try:
                infos[topic] = {**json.loads(_bare(msg.data)), "verified": auth is not None}
            except ValueError:
                pass

        subs = [node.rclpy_node.create_subscription(string, t, lambda m, t=t: take(t, m),
                                                    to_rclpy(TOPICS["server_info"].reader)) for t in topics]
        diag = node.rclpy_node.create_subscription(
            message_class("diagnostic_msgs/msg/DiagnosticArray"), TOPICS["/diagnostics"].name,
            lambda m: health.update({s.name: s for s in m.status}), to_rclpy(TOPICS["/diagnostics"].reader))
        deadline = time.monotonic() + max(1.5, min(wait, 5.0))  # latched infos at once; diagnostics at 1 Hz
        while time.monotonic() < deadline and not (len(infos) == len(topics) and
                                                   all(i.get("node") in health for i in infos.values())):
            node.spin_once(0.05)
        del subs, diag
        out = []
        for info in sorted(infos.values(), key=lambda i: i.get("namespace", "")):
            s = health.get(info.get("node"))
            values = {} if s is None else {kv.key: kv.value for kv in s.values}
            level = None if s is None else {0: "OK", 1: "WARN", 2: "ERROR"}.get(s.level[0], "STALE")
            out.append({k: info.get(k) for k in ("namespace", "scenario", "settings_hash", "host", "serving",
                                                  "action", "verified")}
                       | {"health": level, "health_message": None if s is None else s.message,
                          "queue_length": int(values["queue_length"]) if "queue_length" in values else None})
        return out
    finally:
        node.shutdown()


class FleetError(ClientError):
    """Every graph of a fan-out was lost (``answers``: what was answered, None for the rest)."""

    def __init__(self, message: str, answers: list) -> None:
        super().__init__(message)
        self.answers = answers


def solve_all(clients: dict, goals: list, problem=None, in_flight: int = IN_FLIGHT, on_event=None,
              on_feedback=None) -> list:
    """Every goal of ``goals`` (``Solve.Goal``s) to the serving graphs of ``clients`` (``{namespace:
    GraphClient}``), each graph kept ``in_flight`` goals deep; a goal whose graph was lost (it left the
    graph, or its server died mid-goal) goes again to another graph, said through ``on_event(text)``;
    each goal is answered once. Returns the :class:`GraphAnswer` of each goal, in goal order;
    FleetError (with the answers so far) once every graph is lost with goals left.
    ``on_feedback(i)``: the feedback callback of goal ``i`` (None: none)."""
    answers: list = [None] * len(goals)
    todo = list(range(len(goals)))  # goal indices not yet sent (or sent again), in order
    live = dict(clients)
    pending: dict = {ns: {} for ns in live}  # ns -> {goal index: result future}
    say = on_event or (lambda text: None)

    def drop(ns: str, what: str) -> None:
        """Graph ``ns`` is out (``what`` happened): its goals go to the others (FleetError if none is left)."""
        nonlocal todo
        lost = sorted(pending.pop(ns))
        del live[ns]
        todo = sorted(set(todo) | set(lost))
        say(f"graph {ns} {what}; {len(lost)} goal(s) sent again to {', '.join(live) or 'no other graph'}")
        if not live:
            raise FleetError(f"no graph left (the last, {ns}, {what}); {sum(a is not None for a in answers)} of "
                             f"{len(goals)} goal(s) answered", answers) from None

    while todo or any(pending.values()):
        for ns in list(live):
            c = live[ns]
            try:
                while todo and len(pending[ns]) < in_flight:
                    i = todo[0]
                    fb = None if on_feedback is None else on_feedback(i)
                    pending[ns][i] = c.send(goals[i], on_feedback=fb).get_result_async()
                    todo.pop(0)
                for i, f in list(pending[ns].items()):
                    if f.done():
                        a = c.answer(f.result().status, f.result().result, problem)
                        if a.status == "aborted" and a.detail.startswith(NOT_SERVING):  # sent again, with the rest
                            raise GoalRejected(f"{ns} aborted a goal: {a.detail}", a.detail)
                        del pending[ns][i]
                        answers[i] = a
                c.check_server("while its goals were under way")
                c.spin(0.005)
            except GoalRejected as e:
                if (e.reason or "").startswith("queue_full"):  # full for now (other clients): later
                    c.spin(0.05)
                    continue
                if not (e.reason or "").startswith(NOT_SERVING):
                    raise  # the goal itself (malformed): no graph would take it
                drop(ns, f"stopped serving ({e.reason})")  # its goals go elsewhere
            except (ServerLost, NoServer) as e:
                drop(ns, f"lost ({e})")
    return answers
