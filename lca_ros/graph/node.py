"""The nodes' handle on ROS 2: an ``rclpy.node.Node`` with its executor, and the ``--ros-args``.

:class:`RosNode` owns a real rclpy node (parameter services, ``/rosout``, type descriptions, any
rmw) and an executor of its own; the layer nodes use a few methods on it: ``create_publisher``,
``create_subscription``, ``create_timer`` (rclpy's, with the project's QoS profiles),
``declare_parameter`` (returns the value), ``get_parameter`` (the value), ``add_validator``,
``get_logger``, ``spin_once``, ``shutdown``, ``full_name``.

ROS arguments: :func:`init` hands the process's ``--ros-args ...`` to ``rclpy.init``, so rcl applies
them as in any rclpy node: ``-r`` remaps (topics, ``__node``, ``__ns``), ``-p`` and
``--params-file`` (wildcards, per-node sections; later ones win), ``--log-level``, ``--enclave``.
:func:`split_ros_args` takes them out of a command line, as rcl delimits them.

Parameters: :meth:`RosNode.declare_parameter` declares a value (checked by the caller,
:mod:`lca_ros.nodes.params`) with a ``ParameterDescriptor`` (type, description, range,
read-only); a mapping is a YAML string parameter. :meth:`RosNode.override` is the node's value of
a parameter from its ROS arguments (what rcl resolved for this node), else from ``--set``. An
integer for a double parameter is that number, at start and at run time (a pre-set callback
converts it before rclpy's type check). A set request at run time is checked by rclpy (type,
range, read-only) and then by the node's validators; a refusal carries the reason in the
service's result and changes nothing.

Managed (``managed=True``: ``lca-ros run NODE --serve``, ``lca-ros launch --serve``): the rclpy node
is a ``rclpy.lifecycle.LifecycleNode`` (the ``lifecycle_msgs`` services ``~/change_state``,
``~/get_state``, ... and ``~/transition_event``, as ``ros2 lifecycle`` drives them) whose transitions
run the hooks given to :meth:`RosNode.on_transition` (a hook returns the reason it fails, or None).
What ``configure`` creates (publishers, subscriptions, timers, services, clients, action servers),
``cleanup`` destroys (:meth:`RosNode.entities`, :meth:`RosNode.destroy_since`); parameters stay
declared, and a second ``configure`` declares them again with the values they have.

With a message ``key`` (:mod:`.auth`), :meth:`RosNode.publisher` signs what it publishes on an
``authenticated`` topic of the table and :meth:`RosNode.subscription` hands its callback only
the authentic samples (the others are dropped with a rate-limited line); without one it signs
and checks nothing, and says so once.
"""

from __future__ import annotations

import os
import re
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import rclpy
import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from rclpy.node import Node as _RclpyNode
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.validate_namespace import validate_namespace

from . import env as ros_env
from .auth import Authenticator, SignedPublisher
from .msgs import message_class
from .qos import QOS_DEFAULT, to_rclpy
from .ratelog import RateLimitedLog

__all__ = ["ASK_AGAIN_S", "TRANSITIONS", "Asking", "RosNode", "check_namespace", "init", "shutdown", "split_node_name",
           "split_ros_args"]

#: The lifecycle transitions a managed node runs hooks for (``ros2 lifecycle set NODE <transition>``).
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup", "shutdown")
#: A service request unanswered this long is followed up (asked again where that is harmless): a server
#: drops the response to a client whose response reader it has not discovered yet (rmw_fastrtps logs
#: "failed to send response (timeout)"); a new client's first request meets it under load
ASK_AGAIN_S = 1.0


class Asking:
    """A query sent again every :data:`ASK_AGAIN_S` while none of its sends is answered (a lost
    response): ``Asking(send)``, ``send()`` a client call returning its future; :meth:`poll` the first
    answer of any send, else None (sending again when due). ``delay``: the first send that much later."""

    def __init__(self, send: Callable[[], Any], delay: float = 0.0) -> None:
        self.send, self.futures, self.due = send, [], time.monotonic() + delay

    def poll(self) -> Any:
        done = next((f for f in self.futures if f.done()), None)
        if done is not None:
            return done.result()
        now = time.monotonic()
        if now >= self.due:
            self.futures.append(self.send())
            self.due = now + ASK_AGAIN_S
        return None

_lock = threading.Lock()


def init(args: Sequence[str] | None = None) -> None:
    """``rclpy.init`` once per process with the ROS arguments ``args`` (``["--ros-args", ...]``),
    after the loopback rule of :mod:`.env` is applied; ValueError (one line) for arguments rcl refuses."""
    with _lock:
        if not rclpy.ok():
            ros_env.apply()
            # the process's own SIGINT/SIGTERM handling decides when to stop (lca_ros.nodes.process)
            try:
                rclpy.init(args=["lca_ros", *(args or [])], signal_handler_options=SignalHandlerOptions.NO)
            except Exception as e:  # noqa: BLE001  (rclpy's RCLError, UnknownROSArgsError)
                raise ValueError(f"--ros-args: {_rcl_reason(e)}") from None


def _rcl_reason(e: Exception) -> str:
    """rcl's error without its source locations (``..., at /project/src/rcl/arguments.c:352``)."""
    if type(e).__name__ == "UnknownROSArgsError":
        return f"unknown ROS arguments {e}"
    text = str(e).split("failed to initialize rcl: ", 1)[-1]
    return re.sub(r"(, at [^,]+:\d+)+$", "", text)


def shutdown() -> None:
    with _lock:
        if rclpy.ok():
            rclpy.shutdown()


def check_namespace(namespace: str) -> str:
    """``namespace`` if it is a valid absolute ROS namespace (``/robot1``), else ValueError with rcl's reason."""
    try:
        validate_namespace(namespace)
    except Exception as e:  # noqa: BLE001  (rclpy raises InvalidNamespaceException)
        why = str(e).splitlines()[0].removeprefix("Invalid namespace: ").rstrip(":")
        raise ValueError(f"namespace {namespace!r}: {why}") from None
    return namespace


def split_node_name(full_name: str) -> tuple[str, str]:
    """``/lca/planner`` -> ``("/lca", "planner")``."""
    ns, _, name = full_name.rpartition("/")
    return (ns or "/"), name


def _make_executor():
    """rclpy's C++ EventsExecutor (Jazzy, ``rclpy.experimental``) where it loads, else the
    SingleThreadedExecutor (``LCA_ROS_RCLPY_EXECUTOR=single`` picks it): the Python executor
    rebuilds its wait set on every ``spin_once``, which costs more than a message hop."""

    if os.environ.get("LCA_ROS_RCLPY_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor  # noqa: PLC0415  (optional: the SingleThreadedExecutor otherwise)

            return EventsExecutor()
        except (ImportError, AttributeError):
            pass
    return SingleThreadedExecutor()


def _descriptor(name: str, value: Any, description: str, value_range: tuple | None, read_only: bool):
    kind = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
            float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}[type(value)]
    d = ParameterDescriptor(name=name, type=kind, description=description, read_only=read_only)
    if value_range is not None and kind == ParameterType.PARAMETER_DOUBLE:
        d.floating_point_range = [FloatingPointRange(from_value=float(value_range[0]), to_value=float(value_range[1]))]
    elif value_range is not None and kind == ParameterType.PARAMETER_INTEGER:
        d.integer_range = [IntegerRange(from_value=int(value_range[0]), to_value=int(value_range[1]), step=1)]
    return d


class _ManagedNode(LifecycleNode):
    """rclpy's LifecycleNode whose transitions run the hooks of its :class:`RosNode` (a hook returns
    None, or the reason the transition fails: logged, and the node stays where it was)."""

    def __init__(self, name: str, namespace: str, hooks: dict) -> None:
        self._lca_hooks = hooks
        super().__init__(name, namespace=namespace)

    def _run(self, transition: str):
        hook = self._lca_hooks.get(transition)
        try:
            reason = hook() if hook is not None else None
        except Exception as e:  # noqa: BLE001  (a failed transition is the node's answer, not its end)
            reason = f"{type(e).__name__}: {e}"
        if reason:
            self.get_logger().error(f"{transition} failed: {reason}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_configure(self, state):
        return self._run("configure")

    def on_activate(self, state):
        return self._run("activate")

    def on_deactivate(self, state):
        return self._run("deactivate")

    def on_cleanup(self, state):
        return self._run("cleanup")

    def on_shutdown(self, state):
        return self._run("shutdown")


class RosNode:
    """See the module docstring. ``full_name``: the node's name before any ``__node`` / ``__ns``
    remap; ``parameter_overrides``: its ``--set`` values (its ROS arguments win over them); ``key``:
    the graph's message key (None: no authentication)."""

    def __init__(self, full_name: str, parameter_overrides: Mapping[str, Any] | None = None,
                 context=None, key: bytes | None = None, managed: bool = False) -> None:
        init()
        ns, name = split_node_name(full_name)
        self._hooks: dict[str, Callable[[], str | None]] = {}
        self.managed = bool(managed)
        self._node = _ManagedNode(name, ns, self._hooks) if managed else _RclpyNode(name, namespace=ns)
        self._executor = _make_executor()
        self._executor.add_node(self._node)
        # what rcl resolved for this node from -p and --params-file (rclpy keeps it as _parameter_overrides)
        ros = {k: p.value for k, p in getattr(self._node, "_parameter_overrides", {}).items()}
        self._overrides = {**dict(parameter_overrides or {}), **ros}
        self._mappings: set[str] = set()  # parameters that hold a mapping (a YAML string in ROS)
        self._validators: list[Callable[[dict], str | None]] = []
        self._node.add_pre_set_parameters_callback(self._as_declared)
        self._node.add_on_set_parameters_callback(self._on_set)
        self._shutdown = False
        self._auth = Authenticator(key) if key else None
        self._auth_log: RateLimitedLog | None = None
        self.unauthentic = 0  # samples refused as not authentic

    # ---------------------------------------------------------------- entities
    @property
    def rclpy_node(self) -> _RclpyNode:
        return self._node

    @property
    def full_name(self) -> str:
        return self._node.get_fully_qualified_name()

    @property
    def namespace(self) -> str:
        return self._node.get_namespace()

    # ---------------------------------------------------------------- lifecycle
    def on_transition(self, transition: str, hook: Callable[[], str | None]) -> None:
        """Run ``hook()`` on lifecycle ``transition`` (one of :data:`TRANSITIONS`; a managed node)."""
        if transition not in TRANSITIONS:
            raise ValueError(f"unknown transition {transition!r}; expected one of {TRANSITIONS}")
        self._hooks[transition] = hook

    @property
    def lifecycle_state(self) -> str:
        """The managed node's lifecycle state (``unconfigured``, ``inactive``, ``active``, ...);
        ``active`` for an unmanaged node."""
        return self._node._state_machine.current_state[1] if self.managed else "active"

    def entities(self) -> set[int]:
        """The ids of the node's publishers, subscriptions, timers, services, clients and waitables now."""
        n = self._node
        return {id(e) for group in (n.publishers, n.subscriptions, n.timers, n.services, n.clients, n.waitables)
                for e in group}

    def destroy_since(self, before: set[int]) -> None:
        """Destroy the entities created since :meth:`entities` returned ``before`` (a cleanup)."""
        n = self._node
        for group, destroy in ((n.timers, n.destroy_timer), (n.subscriptions, n.destroy_subscription),
                               (n.publishers, n.destroy_publisher), (n.services, n.destroy_service),
                               (n.clients, n.destroy_client)):
            for e in [e for e in group if id(e) not in before]:
                destroy(e)
        for w in [w for w in n.waitables if id(w) not in before]:  # action servers
            n.remove_waitable(w)
            getattr(w, "destroy", lambda: None)()

    @property
    def authenticator(self) -> Authenticator | None:
        """The graph's message key as an :class:`~.auth.Authenticator` (None: no key)."""
        return self._auth

    def create_publisher(self, msg_type: type, topic: str, qos=None):
        return self._node.create_publisher(msg_type, topic, to_rclpy(qos or QOS_DEFAULT))

    def create_subscription(self, msg_type: type, topic: str, callback: Callable[[Any], None], qos=None,
                            raw: bool = False):
        # rclpy's Subscription.get_publisher_count is the matched count:
        # a reader that counts a publisher receives what it writes from then on
        return self._node.create_subscription(msg_type, topic, callback, to_rclpy(qos or QOS_DEFAULT), raw=raw)

    def publisher(self, topic):
        """A publisher of ``topic`` (an entry of :data:`.topics.TOPICS`: its name in the node's
        namespace, its type, its writer QoS), signing where the topic is authenticated."""
        pub = self.create_publisher(message_class(topic.type), topic.name, topic.writer)
        return SignedPublisher(pub, self._auth) if self._authenticates(topic) else pub

    def subscription(self, topic, callback: Callable[[Any], None], raw: bool = False):
        """A subscription to ``topic`` (its name in the node's namespace, its type, its reader QoS);
        on an authenticated topic ``callback`` gets the authentic samples only."""
        if self._authenticates(topic) and not raw:
            name = self._node.resolve_topic_name(topic.name)
            callback = self._auth.checked(callback, name, lambda msg, why: self._refused(name, why))
        return self.create_subscription(message_class(topic.type), topic.name, callback, topic.reader, raw=raw)

    @staticmethod
    def wait_acked(publisher, timeout_s: float) -> bool:
        """Block until every matched reliable reader has acknowledged what ``publisher`` wrote (at
        most ``timeout_s``); whether they all did."""
        return publisher.wait_for_all_acked(Duration(seconds=timeout_s))

    @property
    def tag_key(self) -> bytes | None:
        """Whether the node signs (its key's presence; the key itself stays inside)."""
        return None if self._auth is None else b"set"

    def tag(self, msg, scope: str) -> str:
        """``msg``'s HMAC tag under ``scope`` (:meth:`.auth.Authenticator.tag`); "" without a key."""
        return "" if self._auth is None else self._auth.tag(msg, scope)

    def _authenticates(self, topic) -> bool:
        if not getattr(topic, "authenticated", False):
            return False
        if self._auth is None and self._auth_log is None:
            self._auth_log = RateLimitedLog(self.get_logger())
            self.get_logger().warn("no message key (LCA_ROS_KEY_FILE): the graph's messages are neither signed nor "
                                   "checked")
        return self._auth is not None

    def _refused(self, topic: str, why: str) -> None:
        self.unauthentic += 1
        self._auth_log = self._auth_log or RateLimitedLog(self.get_logger())
        self._auth_log.warn(topic, why)

    def create_timer(self, period_s: float, callback: Callable[[], None]):
        if period_s <= 0:
            raise ValueError(f"timer period must be > 0, got {period_s}")
        return self._node.create_timer(period_s, callback)

    # ---------------------------------------------------------------- parameters
    def override(self, name: str, default: Any = None) -> Any:
        """The node's ``--ros-args -p`` value of parameter ``name``, else ``default``."""
        return self._overrides.get(name, default)

    def declare_parameter(self, name: str, default: Any, description: str = "",
                          value_range: tuple | None = None, read_only: bool = False) -> Any:
        """Declare ``name`` with its override (:meth:`override`) or ``default``, typed as ``default``
        (an integer for a real parameter is that number; a mapping is a YAML string parameter);
        returns the value. Checking it is the caller's (:mod:`lca_ros.nodes.params`)."""
        if self._node.has_parameter(name):  # declared by an earlier configure (a managed node): as it is now
            return self.get_parameter(name)
        value = self._typed(self.override(name, default), default)
        ros_value = yaml.safe_dump(value, default_flow_style=True).strip() if isinstance(value, dict) else value
        if isinstance(default, dict):
            self._mappings.add(name)
        try:
            self._node.declare_parameter(name, ros_value, _descriptor(name, ros_value, description, value_range,
                                                                      read_only), ignore_override=True)
        except ParameterException as e:  # out of its range: the user's value, said in one line
            reason = str(e).split("Reason: ", 1)[-1].rsplit(":", 1)[0]
            raise ValueError(f"parameter {name!r}: {reason}") from None
        return value

    def unused_overrides(self) -> list[str]:
        """The names among the node's ROS-argument overrides that it did not declare (in a
        ``/**`` section or a ``-p`` meant for another node)."""
        return sorted(k for k in getattr(self._node, "_parameter_overrides", {}) if not self._node.has_parameter(k))

    def _as_declared(self, params: list) -> list:
        """Pre-set callback: an integer for a double parameter becomes that double (``param set rho 10``)."""
        out = []
        for p in params:
            kind = self._node.describe_parameter(p.name).type if self._node.has_parameter(p.name) else None
            if kind == ParameterType.PARAMETER_DOUBLE and p.type_ == Parameter.Type.INTEGER:
                p = Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))
            out.append(p)
        return out

    @staticmethod
    def _typed(value: Any, like: Any) -> Any:
        if isinstance(like, float) and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if isinstance(like, dict) and isinstance(value, str):
            parsed = yaml.safe_load(value)
            return parsed if isinstance(parsed, dict) else value
        return value

    def get_parameter(self, name: str) -> Any:
        value = self._node.get_parameter(name).value
        return self._typed(value, {}) if name in self._mappings else value

    def add_validator(self, check: Callable[[dict], str | None]) -> None:
        """``check({name: new value})`` returns the reason to refuse a set request, or None."""
        self._validators.append(check)

    def _on_set(self, params) -> SetParametersResult:
        values = {p.name: p.value for p in params}
        for check in self._validators:
            reason = check(values)
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def get_logger(self):
        return self._node.get_logger()

    # ---------------------------------------------------------------- executor
    def spin_once(self, timeout: float | None = None) -> bool:
        if self._shutdown:
            return False
        self._in_spin = True
        try:
            self._executor.spin_once(timeout_sec=timeout)
        finally:
            self._in_spin = False
            if self._shutdown:  # shut down from one of its callbacks: now that the executor is idle
                self._destroy()
        return True

    def spin(self) -> None:
        while not self._shutdown and rclpy.ok():
            self.spin_once(0.1)

    @property
    def is_shutdown(self) -> bool:
        return self._shutdown

    def shutdown(self) -> None:
        if self._shutdown:
            return
        self._shutdown = True
        if not getattr(self, "_in_spin", False):  # (an executor cannot be shut down from its own callback)
            self._destroy()

    def _destroy(self) -> None:
        if getattr(self, "_destroyed", False):
            return
        self._destroyed = True
        # The executor first: its shutdown takes its callbacks off every entity and lets go of them
        # while all are alive; destroy_node then finalizes each at once, in rclpy's order (a
        # subscription's event handlers before it). The other way round, what the executor still
        # held was finalized only as it let go, in its own order (subscriptions before the
        # waitables, among them their event handlers): seen as a segfault in EventHandler.__exit__.
        for step in (self._executor.shutdown, self._node.destroy_node):
            try:
                step()
            except Exception:  # noqa: BLE001  (rclpy already shut down)
                pass


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``argv`` as ``(its own arguments, its ROS arguments)``, delimited as rcl does: each
    ``--ros-args`` opens a section that runs to the next ``--`` (dropped) or the end; the ROS
    arguments keep their ``--ros-args`` flags (what ``rclpy.init(args=...)`` takes)."""
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for a in argv:
        if a == "--ros-args":
            inside = True
            ros.append(a)
        elif inside and a == "--":
            inside = False
        else:
            (ros if inside else own).append(a)
    return own, ros
