"""``lca-ros topic list|echo|hz`` and ``node list|info`` on rclpy's graph API (ros2cli is not on PyPI).

``echo`` decodes any topic whose interface package is installed (the class is imported from the
publisher's type name, ``pkg/msg/Name`` -> ``pkg.msg.Name``) and prints ROS 2 YAML like
``ros2 topic echo`` (a small writer of our own, :func:`msg_to_yaml`: rosidl_runtime_py is not on
PyPI), ``---`` between messages; ``--no-arr`` prints ``'<sequence type: double, length: 21>'``
in place of each sequence, as ros2 does. The reader's QoS follows the publisher's (a latched
topic is read transient-local). Topic names are validated as ROS names first.
"""

from __future__ import annotations

import array
import math
import statistics
import sys
import time
from collections import deque
from typing import Any, TextIO

import yaml
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.validate_full_topic_name import validate_full_topic_name

from .msgs import message_class
from .node import RosNode, split_node_name

__all__ = ["topic_list", "topic_echo", "topic_hz", "node_list", "node_info", "msg_to_dict", "msg_to_yaml",
           "validate_topic"]


def _tool_node():
    return RosNode(f"/_lca_cli_{int(time.time() * 1e3) % 10**9}")


def validate_topic(topic: str) -> str:
    """``topic`` if it is a valid absolute or relative ROS topic name, else ValueError with the reason."""

    try:
        validate_full_topic_name(topic if topic.startswith("/") else "/" + topic)
    except Exception as e:  # noqa: BLE001  (rclpy raises InvalidTopicNameException)
        raise ValueError(f"invalid topic name {topic!r}: {str(e).splitlines()[0]}") from None
    return topic


def _discover(node, wait: float, settle: float = 1.5, extra: float = 5.0) -> dict[str, list[str]]:
    """The graph's topics after at least ``wait`` s, and until the nodes and topics seen have not
    changed for ``settle`` s (at most ``extra`` s more): a new participant learns a graph gradually
    (a node is known once its participant's latched ``ros_discovery_info`` arrives, which on a busy
    machine can take a reliable writer's heartbeat period), and there is no ros2 daemon here."""
    start = time.monotonic()
    seen, since = None, start
    while True:
        node.spin_once(0.05)
        g = node.rclpy_node
        now_seen = (frozenset(map(tuple, g.get_node_names_and_namespaces())),
                    frozenset(n for n, _ in g.get_topic_names_and_types()))
        now = time.monotonic()
        if now_seen != seen:
            seen, since = now_seen, now
        if now - start >= wait and (now - since >= settle or now - start >= wait + extra):
            return dict(g.get_topic_names_and_types())


def topic_list(wait: float = 1.0, show_types: bool = False, file: TextIO | None = None) -> list[str]:
    node = _tool_node()
    try:
        topics = _discover(node, wait)
    finally:
        node.shutdown()
    for name in sorted(topics):
        if file is not None:
            print(f"{name} [{', '.join(topics[name])}]" if show_types else name, file=file)
    return sorted(topics)


# --------------------------------------------------------------------------- YAML
def _is_msg(value: Any) -> bool:
    return hasattr(value, "get_fields_and_field_types")


def msg_to_dict(msg: Any, no_arr: bool = False, field_type: str = "") -> Any:
    """A generated message -> dicts, lists and scalars in field order (for YAML)."""
    if _is_msg(msg):
        return {name: msg_to_dict(getattr(msg, name), no_arr, ftype)
                for name, ftype in msg.get_fields_and_field_types().items()}
    if isinstance(msg, (list, tuple, array.array)) or type(msg).__name__ == "ndarray":
        if no_arr:
            inner = field_type.split("<", 1)[-1].rstrip(">").split(",")[0] if "<" in field_type else field_type
            return f"<sequence type: {inner.rstrip('[]') or 'unknown'}, length: {len(msg)}>"
        return [msg_to_dict(v, no_arr) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    if hasattr(msg, "item"):  # numpy scalar
        return msg.item()
    return msg


def _dumper():
    class Dumper(yaml.SafeDumper):
        pass

    def float_repr(dumper, value: float):
        text = ".nan" if math.isnan(value) else (".inf" if value > 0 else "-.inf") if math.isinf(value) else repr(value)
        return dumper.represent_scalar("tag:yaml.org,2002:float", text)

    Dumper.add_representer(float, float_repr)
    return Dumper


def msg_to_yaml(msg: Any, no_arr: bool = False) -> str:
    """YAML text of a message, as ``ros2 topic echo`` prints it (without the ``---``)."""

    return yaml.dump(msg_to_dict(msg, no_arr), Dumper=_dumper(), sort_keys=False, default_flow_style=False,
                     allow_unicode=True)


# --------------------------------------------------------------------------- echo / hz
def _subscribe(node, topic: str, callback, timeout: float | None):
    """A subscription to ``topic`` with the publisher's type and a QoS that matches it."""

    validate_topic(topic)
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        infos = node.rclpy_node.get_publishers_info_by_topic(topic)
        if infos:
            break
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"no publisher on {topic} found within {timeout:g} s")
        node.spin_once(0.05)
    msg_type = message_class(infos[0].topic_type)
    qos = QoSProfile(depth=10)
    if all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for i in infos):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    return node.rclpy_node.create_subscription(msg_type, topic, callback, qos)


def topic_echo(topic: str, once: bool = False, count: int | None = None, timeout: float | None = None,
               file: TextIO | None = sys.stdout, no_arr: bool = False) -> list[Any]:
    """Print ``topic``'s messages as YAML documents separated by ``---``; returns them."""
    count = 1 if once else count
    received: list[Any] = []

    def on_msg(msg) -> None:
        if count is not None and len(received) >= count:
            return
        received.append(msg)
        if file is not None:
            file.write(msg_to_yaml(msg, no_arr) + "---\n")
            file.flush()

    node = _tool_node()
    try:
        deadline = None if timeout is None else time.monotonic() + timeout
        _subscribe(node, topic, on_msg, timeout)
        while (count is None or len(received) < count) and (deadline is None or time.monotonic() < deadline):
            node.spin_once(0.05)
    except KeyboardInterrupt:
        pass
    finally:
        node.shutdown()
    return received


def topic_hz(topic: str, window: int = 10_000, duration: float | None = 5.0, file: TextIO | None = sys.stdout,
             print_period: float = 1.0) -> float | None:
    """Print the rate of ``topic`` every ``print_period`` s like ``ros2 topic hz``; the final rate."""
    stamps: deque[float] = deque(maxlen=window + 1)
    node = _tool_node()
    rate = None
    try:
        _subscribe(node, topic, lambda _m: stamps.append(time.monotonic()), duration if duration else None)
        start = time.monotonic()
        next_print = start + print_period
        while duration is None or time.monotonic() < start + duration:
            node.spin_once(0.02)
            if time.monotonic() >= next_print:
                next_print += print_period
                rate = _print_rate(stamps, file)
    except KeyboardInterrupt:
        pass
    finally:
        node.shutdown()
    return _print_rate(stamps, None) if len(stamps) > 1 else rate


def _print_rate(stamps: deque[float], file: TextIO | None) -> float | None:
    """Print ``average rate`` and the interval statistics as ``ros2 topic hz`` does; the rate."""

    if len(stamps) < 2:
        if file is not None:
            print("no new messages", file=file)
        return None
    ts = list(stamps)
    deltas = [b - a for a, b in zip(ts, ts[1:])]
    mean = statistics.fmean(deltas)
    rate = 1.0 / mean if mean > 0 else float("inf")
    if file is not None:
        print(f"average rate: {rate:.3f}\n\tmin: {min(deltas):.3f}s max: {max(deltas):.3f}s "
              f"std dev: {statistics.pstdev(deltas):.5f}s window: {len(deltas)}", file=file, flush=True)
    return rate


# --------------------------------------------------------------------------- nodes
def _visible(ns: str, name: str) -> str | None:
    return None if name.startswith("_") else f"{ns.rstrip('/')}/{name}"


def node_list(wait: float = 1.0, file: TextIO | None = None) -> list[str]:
    """Full names of the nodes in the graph (hidden ``_`` nodes left out, as ``ros2 node list``)."""
    node = _tool_node()
    try:
        _discover(node, wait)
        names = sorted({n for name, ns in node.rclpy_node.get_node_names_and_namespaces()
                        if (n := _visible(ns, name))})
    finally:
        node.shutdown()
    if file is not None:
        for n in names:
            print(n, file=file)
    return names


def node_info(full_name: str, wait: float = 1.0, file: TextIO | None = None) -> dict[str, dict[str, list[str]]]:
    """Publishers, subscribers and services of node ``full_name``, as ``ros2 node info`` prints them."""

    ns, name = split_node_name(full_name)
    node = _tool_node()
    try:
        _discover(node, wait)
        known = {f"{n_ns.rstrip('/')}/{n}" for n, n_ns in node.rclpy_node.get_node_names_and_namespaces()}
        if full_name not in known:
            raise ValueError(f"node {full_name!r} not found (nodes: {', '.join(sorted(known)) or 'none'})")
        g = node.rclpy_node
        info = {"Subscribers": dict(g.get_subscriber_names_and_types_by_node(name, ns)),
                "Publishers": dict(g.get_publisher_names_and_types_by_node(name, ns)),
                "Service Servers": dict(g.get_service_names_and_types_by_node(name, ns)),
                "Service Clients": dict(g.get_client_names_and_types_by_node(name, ns))}
    finally:
        node.shutdown()
    if file is not None:
        print(full_name, file=file)
        for section, entries in info.items():
            print(f"  {section}:", file=file)
            for topic in sorted(entries):
                print(f"    {topic}: {', '.join(entries[topic])}", file=file)
    return info
