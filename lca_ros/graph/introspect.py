"""Graph introspection like the ``ros2`` CLI: topic list / echo / hz and node list.

Topics are discovered from the DDS builtin topics (DCPSPublication / DCPSSubscription),
nodes from ``ros_discovery_info`` (``rmw_dds_common/msg/ParticipantEntitiesInfo``),
filtered to participants that are still alive (DCPSParticipant). Message types are
resolved by name among the known schemas (lca_msgs and ROS 2 common_interfaces).
"""

from __future__ import annotations

import math
import statistics
import sys
import time
from collections import deque
from typing import Any, TextIO

import yaml
from cyclonedds.builtin import (
    BuiltinDataReader,
    BuiltinTopicDcpsParticipant,
    BuiltinTopicDcpsPublication,
    BuiltinTopicDcpsSubscription,
)
from cyclonedds.core import InstanceState, Policy, ReadCondition, SampleState, ViewState
from cyclonedds.sub import DataReader

from .context import DISCOVERY_TOPIC, Context
from .naming import dds_to_topic, topic_to_dds
from .qos import QOS_DISCOVERY_INFO, QoSProfile, to_dds_qos
from .schema import get_type, ros_type_name, type_hash

__all__ = ["topic_list", "topic_types", "topic_echo", "topic_hz", "node_list", "msg_to_dict",
           "msg_to_yaml"]

_ALIVE = SampleState.Any | ViewState.Any | InstanceState.Alive


def _tool_context(context: Context | None) -> Context:
    return context or Context(publish_discovery=False)


def _endpoints(ctx: Context, wait: float, publications_only: bool = False) -> list[Any]:
    """Alive remote endpoints seen within ``wait`` seconds."""
    topics = [BuiltinTopicDcpsPublication]
    if not publications_only:
        topics.append(BuiltinTopicDcpsSubscription)
    readers = [BuiltinDataReader(ctx.participant, t) for t in topics]
    time.sleep(wait)
    found = []
    for reader in readers:
        found += [s for s in reader.read(N=10_000, condition=ReadCondition(reader, _ALIVE))
                  if s.sample_info.valid_data]
    return found


def topic_types(wait: float = 1.0, context: Context | None = None) -> dict[str, list[str]]:
    """ROS topics currently in the graph -> their ROS type names.

    Parameters
    ----------
    wait : float
        Discovery time in seconds.
    """
    ctx = _tool_context(context)
    out: dict[str, set[str]] = {}
    for ep in _endpoints(ctx, wait):
        topic = dds_to_topic(ep.topic_name)
        if topic is None:
            continue
        try:
            tname = ros_type_name(ep.type_name)
        except ValueError:
            tname = ep.type_name
        out.setdefault(topic, set()).add(tname)
    return {k: sorted(v) for k, v in sorted(out.items())}


def topic_list(wait: float = 1.0, show_types: bool = False, file: TextIO | None = None,
               context: Context | None = None) -> list[str]:
    """Print and return the ROS topics in the graph, like ``ros2 topic list [-t]``."""
    types = topic_types(wait, context)
    lines = [f"{t} [{', '.join(ts)}]" if show_types else t for t, ts in types.items()]
    if file is not None:
        for line in lines:
            print(line, file=file)
    return list(types)


# --------------------------------------------------------------------------- YAML
def msg_to_dict(msg: Any) -> Any:
    """Message -> plain dict/list/scalars in field order (for YAML/JSON)."""
    if hasattr(msg, "__dataclass_fields__"):
        return {name: msg_to_dict(getattr(msg, name)) for name in msg.__dataclass_fields__}
    if isinstance(msg, (list, tuple)):
        return [msg_to_dict(v) for v in msg]
    if isinstance(msg, (bytes, bytearray)):
        return list(msg)
    return msg


class _Dumper(yaml.SafeDumper):
    pass


def _float_repr(dumper: yaml.SafeDumper, value: float) -> Any:
    if math.isnan(value):
        text = ".nan"
    elif math.isinf(value):
        text = ".inf" if value > 0 else "-.inf"
    else:
        text = repr(value)
    return dumper.represent_scalar("tag:yaml.org,2002:float", text)


_Dumper.add_representer(float, _float_repr)


def msg_to_yaml(msg: Any) -> str:
    """YAML text of a message, as ``ros2 topic echo`` prints it (no ``---``)."""
    return yaml.dump(msg_to_dict(msg), Dumper=_Dumper, sort_keys=False,
                     default_flow_style=False, allow_unicode=True)


# --------------------------------------------------------------------------- echo / hz
def _find_publication(ctx: Context, topic: str, timeout: float | None) -> Any:
    dds_name = topic_to_dds(topic)
    reader = BuiltinDataReader(ctx.participant, BuiltinTopicDcpsPublication)
    cond = ReadCondition(reader, _ALIVE)
    deadline = None if timeout is None else time.monotonic() + timeout
    while True:
        for ep in reader.read(N=10_000, condition=cond):
            if ep.sample_info.valid_data and ep.topic_name == dds_name:
                return ep
        if deadline is not None and time.monotonic() > deadline:
            raise TimeoutError(f"no publisher on {topic} found within {timeout} s")
        time.sleep(0.05)


def _reader_for(ctx: Context, topic: str, timeout: float | None,
                msg_type: type | None = None) -> DataReader:
    ep = _find_publication(ctx, topic, timeout)
    if msg_type is None:
        msg_type = get_type(ros_type_name(ep.type_name))
    # adapt durability/reliability to the publisher, as ros2 topic echo does
    reliability = ep.qos[Policy.Reliability.Reliable] if ep.qos is not None else None
    durability = ep.qos[Policy.Durability.Volatile] if ep.qos is not None else None
    profile = QoSProfile(
        depth=10,
        reliable=reliability != Policy.Reliability.BestEffort,
        transient_local=durability == Policy.Durability.TransientLocal,
    )
    dds_topic = ctx.topic(topic_to_dds(topic), msg_type)
    return DataReader(ctx.participant, dds_topic, qos=to_dds_qos(profile, type_hash(msg_type)))


def _take_loop(reader: DataReader, deadline: float | None):
    while deadline is None or time.monotonic() < deadline:
        samples = reader.take(N=256)
        if not samples:
            time.sleep(0.001)
            continue
        for s in samples:
            if s.sample_info.valid_data:
                yield s


def topic_echo(topic: str, once: bool = False, count: int | None = None,
               timeout: float | None = None, file: TextIO | None = sys.stdout,
               msg_type: type | None = None, context: Context | None = None) -> list[Any]:
    """Print messages of ``topic`` as YAML documents separated by ``---``.

    Parameters
    ----------
    topic : str
        ROS topic name, e.g. ``/lca/reference``.
    once : bool
        Stop after the first message (same as ``count=1``).
    count : int, optional
        Stop after this many messages.
    timeout : float, optional
        Give up after this many seconds (discovery included); None waits forever.
    file : text stream or None
        Where to print (None: print nothing).
    msg_type : type, optional
        Message class; default: resolved from the publisher's DDS type name.

    Returns
    -------
    list
        The messages received.
    """
    if once:
        count = 1
    ctx = _tool_context(context)
    deadline = None if timeout is None else time.monotonic() + timeout
    reader = _reader_for(ctx, topic, timeout, msg_type)
    received: list[Any] = []
    try:
        for msg in _take_loop(reader, deadline):
            received.append(msg)
            if file is not None:
                file.write(msg_to_yaml(msg) + "---\n")
                file.flush()
            if count is not None and len(received) >= count:
                break
    except KeyboardInterrupt:
        pass
    return received


def topic_hz(topic: str, window: int = 10_000, duration: float | None = 5.0,
             file: TextIO | None = sys.stdout, print_period: float = 1.0,
             context: Context | None = None) -> float | None:
    """Measure and print the publishing rate of ``topic`` like ``ros2 topic hz``.

    Every ``print_period`` seconds prints::

        average rate: 10.001
        	min: 0.100s max: 0.100s std dev: 0.00012s window: 21

    Parameters
    ----------
    window : int
        Number of most recent inter-arrival intervals used.
    duration : float or None
        Measurement time in seconds after discovery (None: until Ctrl-C).

    Returns
    -------
    float or None
        Final average rate in Hz (None if fewer than two messages arrived).
    """
    ctx = _tool_context(context)
    reader = _reader_for(ctx, topic, timeout=duration if duration else None)
    stamps: deque[float] = deque(maxlen=window + 1)
    start = time.monotonic()
    next_print = start + print_period
    deadline = None if duration is None else start + duration
    rate = None
    try:
        while deadline is None or time.monotonic() < deadline:
            for s in reader.take(N=256):
                if s.sample_info.valid_data:
                    stamps.append(time.monotonic())
            now = time.monotonic()
            if now >= next_print:
                next_print += print_period
                rate = _print_rate(stamps, file)
            time.sleep(0.0005)
    except KeyboardInterrupt:
        pass
    return _print_rate(stamps, None) if len(stamps) > 1 else rate


def _print_rate(stamps: deque[float], file: TextIO | None) -> float | None:
    if len(stamps) < 2:
        if file is not None:
            print("no new messages", file=file)
        return None
    ts = list(stamps)
    deltas = [b - a for a, b in zip(ts, ts[1:])]
    mean = statistics.fmean(deltas)
    rate = 1.0 / mean if mean > 0 else float("inf")
    if file is not None:
        std = statistics.pstdev(deltas)
        print(f"average rate: {rate:.3f}\n\tmin: {min(deltas):.3f}s max: {max(deltas):.3f}s "
              f"std dev: {std:.5f}s window: {len(deltas)}", file=file, flush=True)
    return rate


# --------------------------------------------------------------------------- nodes
def node_list(wait: float = 1.0, file: TextIO | None = None,
              context: Context | None = None) -> list[str]:
    """Full names of the ROS nodes in the graph (from ``ros_discovery_info``).

    Parameters
    ----------
    wait : float
        Discovery time in seconds.
    file : text stream, optional
        Also print one name per line, like ``ros2 node list``.
    """
    ctx = _tool_context(context)
    pei = get_type("rmw_dds_common/msg/ParticipantEntitiesInfo")
    topic = ctx.topic(DISCOVERY_TOPIC, pei)
    info_qos = to_dds_qos(QoSProfile(depth=0, transient_local=QOS_DISCOVERY_INFO.transient_local),
                          type_hash(pei))
    reader = DataReader(ctx.participant, topic, qos=info_qos)
    parts = BuiltinDataReader(ctx.participant, BuiltinTopicDcpsParticipant)
    time.sleep(wait)
    alive = {p.key.bytes for p in parts.read(N=10_000, condition=ReadCondition(parts, _ALIVE))
             if p.sample_info.valid_data}
    latest: dict[bytes, Any] = {}
    for s in reader.take(N=10_000):
        if s.sample_info.valid_data:
            latest[bytes(s.gid.data)] = s
    names = set()
    for gid, info in latest.items():
        if gid not in alive and gid != ctx.gid:
            continue
        for n in info.node_entities_info_seq:
            ns = n.node_namespace.rstrip("/")
            names.add(f"{ns}/{n.node_name}")
    out = sorted(names)
    if file is not None:
        for name in out:
            print(name, file=file)
    return out
