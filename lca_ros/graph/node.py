"""Node interface and its Cyclone DDS implementation (rclpy-like, single-threaded).

:class:`Node` is the small interface the solver nodes are written against; an rclpy
adapter can implement it later as a thin class. :class:`DDSNode` implements it directly
on Cyclone DDS with rmw_cyclonedds wire conventions:

* topic ``/foo`` is DDS topic ``rt/foo``, type ``pkg/msg/Name`` is ``pkg::msg::dds_::Name_``;
* every reader/writer carries ``typehash=RIHS01_...;`` in USER_DATA, XCDR1 encoding;
* the node and its endpoints are announced on ``ros_discovery_info``.

Callbacks (subscriptions and timers) only run inside :meth:`DDSNode.spin_once` /
:meth:`DDSNode.spin`, in the calling thread (single-threaded executor semantics). The
executor blocks in a Cyclone DDS WaitSet (GIL released) on one ReadCondition per
subscription plus a GuardCondition used to wake it up, with the timeout set by the next
timer deadline.

Example
-------
>>> node = DDSNode("/lca/talker")                                # doctest: +SKIP
>>> pub = node.create_publisher(String, "/chatter")              # doctest: +SKIP
>>> node.create_timer(0.1, lambda: pub.publish(String(data="hi")))  # doctest: +SKIP
>>> node.spin()                                                  # doctest: +SKIP
"""

from __future__ import annotations

import abc
import sys
import time
import traceback
from collections.abc import Callable, Mapping, Sequence
from typing import Any, TextIO

import yaml
from cyclonedds.core import GuardCondition, ReadCondition, SampleState, ViewState, InstanceState, WaitSet
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader

from .context import Context, delete_entity, get_context, gid_of
from .naming import logger_name, split_node_name, topic_to_dds
from .qos import QOS_DEFAULT, QoSProfile, to_dds_qos
from .schema import type_hash

__all__ = [
    "Node", "DDSNode", "Publisher", "Subscription", "Timer", "Logger",
    "parse_ros_args", "spin_nodes",
]


# --------------------------------------------------------------------------- logging
class Logger:
    """ROS-style logger: ``[INFO] [<sec>.<nsec>] [lca.planner]: message`` on stderr."""

    LEVELS = {"DEBUG": 10, "INFO": 20, "WARN": 30, "ERROR": 40, "FATAL": 50}

    def __init__(self, name: str, level: str = "INFO", stream: TextIO | None = None) -> None:
        self.name = name
        self.level = self.LEVELS[level.upper()]
        self._stream = stream

    def _log(self, level: str, msg: str) -> None:
        if self.LEVELS[level] < self.level:
            return
        ns = time.time_ns()
        stream = self._stream or sys.stderr
        stream.write(f"[{level}] [{ns // 10**9}.{ns % 10**9:09d}] [{self.name}]: {msg}\n")
        stream.flush()

    def debug(self, msg: str) -> None:
        self._log("DEBUG", msg)

    def info(self, msg: str) -> None:
        self._log("INFO", msg)

    def warn(self, msg: str) -> None:
        self._log("WARN", msg)

    warning = warn

    def error(self, msg: str) -> None:
        self._log("ERROR", msg)

    def fatal(self, msg: str) -> None:
        self._log("FATAL", msg)


# --------------------------------------------------------------------------- interface
class Node(abc.ABC):
    """What a node of the lca graph may use (rclpy-like, deliberately small).

    Names are full ROS names: a node ``/lca/planner`` has namespace ``/lca`` and name
    ``planner``; relative topic names resolve against the node's namespace.
    """

    @abc.abstractmethod
    def create_publisher(self, msg_type: type, topic: str, qos: QoSProfile | None = None):
        """Create a publisher; returns an object with ``publish(msg)``."""

    @abc.abstractmethod
    def create_subscription(self, msg_type: type, topic: str,
                            callback: Callable[[Any], None], qos: QoSProfile | None = None):
        """Subscribe; ``callback(msg)`` runs in the spinning thread."""

    @abc.abstractmethod
    def create_timer(self, period_s: float, callback: Callable[[], None]):
        """Call ``callback()`` every ``period_s`` seconds while spinning; returns a timer
        with ``cancel()``."""

    @abc.abstractmethod
    def declare_parameter(self, name: str, default: Any, description: str = "",
                          value_range: tuple | None = None, read_only: bool = False) -> Any:
        """Declare a parameter; returns its value (override if given, else default)."""

    @abc.abstractmethod
    def get_parameter(self, name: str) -> Any:
        """Value of a declared parameter."""

    @abc.abstractmethod
    def get_logger(self) -> Logger:
        """The node's logger (``info``/``warn``/``error``)."""

    @abc.abstractmethod
    def spin_once(self, timeout: float | None = None) -> bool:
        """Run ready callbacks, waiting up to ``timeout`` s; True if any ran."""

    @abc.abstractmethod
    def spin(self) -> None:
        """Run callbacks until :meth:`shutdown` is called."""

    @abc.abstractmethod
    def shutdown(self) -> None:
        """Stop spinning and destroy the node's entities (idempotent)."""

    @property
    @abc.abstractmethod
    def full_name(self) -> str:
        """``/namespace/name``."""


# --------------------------------------------------------------------------- entities
def _matched_count(get_matched, tries: int = 5) -> int:
    """``len(get_matched())``, retried: the cyclonedds binding sizes its buffer in one call and
    fills it in a second, and raises IndexError when a match arrives in between."""
    for _ in range(tries - 1):
        try:
            return len(get_matched())
        except IndexError:
            time.sleep(0.001)
    return len(get_matched())


class Publisher:
    """Writes messages of one type on one topic (created by :meth:`DDSNode.create_publisher`)."""

    def __init__(self, node: "DDSNode", msg_type: type, topic: str, qos: QoSProfile) -> None:
        self.msg_type = msg_type
        self.topic = topic
        self.qos = qos
        dds_topic = node.context.topic(topic_to_dds(topic), msg_type)
        self._writer = DataWriter(node.context.participant, dds_topic,
                                  qos=to_dds_qos(qos, type_hash(msg_type)))
        self.gid = gid_of(self._writer)

    def publish(self, msg: Any) -> None:
        """Publish ``msg`` (must be an instance of ``msg_type``)."""
        if type(msg) is not self.msg_type:
            raise TypeError(
                f"publisher on {self.topic} expects {self.msg_type.__ros_typename__}, "
                f"got {type(msg).__name__}"
            )
        self._writer.write(msg)

    def get_subscription_count(self) -> int:
        """Number of matched subscriptions (local and remote)."""
        return _matched_count(self._writer.get_matched_subscriptions)

    def wait_for_subscribers(self, count: int = 1, timeout: float = 5.0) -> bool:
        """Block until at least ``count`` subscriptions are matched; False on timeout."""
        deadline = time.monotonic() + timeout
        while self.get_subscription_count() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.01)
        return True


class Subscription:
    """Delivers messages of one topic to a callback (see :meth:`DDSNode.create_subscription`)."""

    def __init__(self, node: "DDSNode", msg_type: type, topic: str,
                 callback: Callable[[Any], None], qos: QoSProfile) -> None:
        self.msg_type = msg_type
        self.topic = topic
        self.callback = callback
        dds_topic = node.context.topic(topic_to_dds(topic), msg_type)
        self._reader = DataReader(node.context.participant, dds_topic,
                                  qos=to_dds_qos(qos, type_hash(msg_type)))
        self._condition = ReadCondition(
            self._reader, SampleState.NotRead | ViewState.Any | InstanceState.Any)
        self.gid = gid_of(self._reader)

    def take(self, max_samples: int = 64) -> list[Any]:
        """Take pending valid samples (non-blocking)."""
        samples = self._reader.take(N=max_samples, condition=self._condition)
        return [s for s in samples if s.sample_info.valid_data]

    def get_publisher_count(self) -> int:
        """Number of matched publications."""
        return _matched_count(self._reader.get_matched_publications)


class Timer:
    """Periodic callback driven by the node's executor."""

    def __init__(self, period_s: float, callback: Callable[[], None]) -> None:
        if period_s <= 0:
            raise ValueError(f"timer period must be > 0, got {period_s}")
        self.period = float(period_s)
        self.callback = callback
        self.next_call = time.monotonic() + self.period
        self.cancelled = False

    def cancel(self) -> None:
        self.cancelled = True

    def _fire_if_due(self, now: float) -> bool:
        if self.cancelled or now < self.next_call:
            return False
        self.next_call += self.period
        if self.next_call < now:  # fell behind by more than one period: skip ahead
            self.next_call = now + self.period
        self.callback()
        return True


# --------------------------------------------------------------------------- node
class DDSNode(Node):
    """A ROS 2 node on Cyclone DDS (see module docstring).

    Parameters
    ----------
    full_name : str
        ``/namespace/name``, e.g. ``/lca/planner`` (a bare name goes in ``/``).
    parameter_overrides : Mapping, optional
        Values that override the defaults given to :meth:`declare_parameter`.
    context : Context, optional
        DDS context (default: the process-wide one).
    """

    def __init__(self, full_name: str, parameter_overrides: Mapping[str, Any] | None = None,
                 context: Context | None = None) -> None:
        self.namespace, self.name = split_node_name(full_name)
        self.context = context or get_context()
        self._logger = Logger(logger_name(self.full_name))
        self._overrides = dict(parameter_overrides or {})
        self._params: dict[str, Any] = {}
        self._subs: list[Subscription] = []
        self._pubs: list[Publisher] = []
        self._timers: list[Timer] = []
        self._waitset = WaitSet(self.context.participant)
        self._guard = GuardCondition(self.context.participant)
        self._waitset.attach(self._guard)
        self._shutdown = False
        self.context.add_node(id(self), self.namespace, self.name)

    @property
    def full_name(self) -> str:
        return (self.namespace.rstrip("/") + "/" + self.name)

    # ---------------------------------------------------------------- entities
    def create_publisher(self, msg_type: type, topic: str, qos: QoSProfile | None = None) -> Publisher:
        pub = Publisher(self, msg_type, self._resolve(topic), qos or QOS_DEFAULT)
        self._pubs.append(pub)
        self.context.add_endpoint(id(self), pub.gid, is_writer=True)
        return pub

    def create_subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None],
                            qos: QoSProfile | None = None) -> Subscription:
        sub = Subscription(self, msg_type, self._resolve(topic), callback, qos or QOS_DEFAULT)
        self._subs.append(sub)
        self._waitset.attach(sub._condition)
        self.context.add_endpoint(id(self), sub.gid, is_writer=False)
        return sub

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        timer = Timer(period_s, callback)
        self._timers.append(timer)
        self._guard.set(True)  # let a blocked spin_once recompute its timeout
        return timer

    def _resolve(self, topic: str) -> str:
        return topic if topic.startswith("/") else self.namespace.rstrip("/") + "/" + topic

    # ---------------------------------------------------------------- parameters
    def declare_parameter(self, name: str, default: Any, description: str = "",
                          value_range: tuple | None = None, read_only: bool = False) -> Any:
        """The value only: this transport has no parameter services (description and range unused)."""
        value = self._overrides.get(name, default)
        self._params[name] = value
        return value

    def add_validator(self, check) -> None:
        """No-op: parameters cannot be set from outside on this transport."""

    def get_parameter(self, name: str) -> Any:
        try:
            return self._params[name]
        except KeyError:
            raise KeyError(f"{self.full_name}: parameter {name!r} was not declared") from None

    def set_parameter(self, name: str, value: Any) -> None:
        """Change a declared parameter's value."""
        self.get_parameter(name)
        self._params[name] = value

    def get_logger(self) -> Logger:
        return self._logger

    # ---------------------------------------------------------------- executor
    def _wait_timeout(self, timeout: float | None) -> float | None:
        timers = [t.next_call for t in self._timers if not t.cancelled]
        if timers:
            until = max(0.0, min(timers) - time.monotonic())
            timeout = until if timeout is None else min(timeout, until)
        return timeout

    def spin_once(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` s (None: until something happens) and run ready callbacks.

        Returns True if at least one callback ran. Exceptions raised by callbacks are
        logged and propagated (as rclpy does).
        """
        if self._shutdown:
            return False
        wait = self._wait_timeout(timeout)
        wait_ns = 2**62 if wait is None else int(wait * 1e9)
        if wait_ns > 0:
            self._waitset.wait(wait_ns)
        if self._guard.read():
            self._guard.take()
        ran = False
        try:
            for sub in list(self._subs):
                for msg in sub.take():
                    sub.callback(msg)
                    ran = True
            now = time.monotonic()
            for timer in list(self._timers):
                ran |= timer._fire_if_due(now)
        except Exception:
            self._logger.error(f"callback raised:\n{traceback.format_exc()}")
            raise
        self._timers = [t for t in self._timers if not t.cancelled]
        return ran

    def spin(self) -> None:
        """Spin until :meth:`shutdown` (from a callback, another thread or a signal)."""
        try:
            while not self._shutdown:
                self.spin_once(None)
        except KeyboardInterrupt:
            pass

    def shutdown(self) -> None:
        """Stop spinning and remove the node from the graph."""
        if self._shutdown:
            return
        self._shutdown = True
        self._guard.set(True)
        for t in self._timers:
            t.cancel()
        self.context.remove_node(id(self))
        if self.context.closed:
            return
        for sub in self._subs:
            self._waitset.detach(sub._condition)
            delete_entity(sub._condition)
            delete_entity(sub._reader)
        for pub in self._pubs:
            delete_entity(pub._writer)

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown


def spin_nodes(nodes: Sequence[DDSNode], timeout: float | None = None) -> None:
    """Spin several nodes of one process in turn until all are shut down or ``timeout``."""
    deadline = None if timeout is None else time.monotonic() + timeout
    while any(not n.is_shutdown for n in nodes):
        if deadline is not None and time.monotonic() > deadline:
            return
        for n in nodes:
            n.spin_once(0.001)


def parse_ros_args(argv: Sequence[str]) -> dict[str, Any]:
    """Parameters from ROS-style arguments ``--ros-args -p name:=value ...``.

    Values are parsed as YAML (``-p n:=3`` gives int 3, ``-p flag:=true`` gives True).
    """
    params: dict[str, Any] = {}
    args = list(argv)
    if "--ros-args" not in args:
        return params
    args = args[args.index("--ros-args") + 1:]
    i = 0
    while i < len(args):
        if args[i] in ("-p", "--param") and i + 1 < len(args):
            name, sep, value = args[i + 1].partition(":=")
            if not sep:
                raise ValueError(f"expected -p name:=value, got {args[i + 1]!r}")
            params[name] = yaml.safe_load(value)
            i += 2
        elif args[i] == "--":
            break
        else:
            i += 1
    return params
