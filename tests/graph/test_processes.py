"""Real DDS between separate OS processes on loopback: pub/sub, introspection, bags, latency."""

from __future__ import annotations

import io
import select
import statistics
import time

import pytest
from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsParticipant, BuiltinTopicDcpsPublication
from cyclonedds.core import Policy
from cyclonedds.sub import DataReader

from lca_ros.graph import (
    DDSNode, Reference, bag_topics, get_context, make_header, node_list, read_bag,
    record_bag, topic_echo, topic_hz, topic_list, topic_types, type_hash,
)
from lca_ros.graph.msgs import ParticipantEntitiesInfo
from lca_ros.graph.qos import QoSProfile, to_dds_qos

pytestmark = [pytest.mark.graph, pytest.mark.timeout(90)]


def _wait_line(proc, prefix: str, timeout: float = 20.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        if ready:
            line = proc.stdout.readline()
            if line.startswith(prefix):
                return line.strip()
            if not line and proc.poll() is not None:
                break
    raise AssertionError(f"no {prefix!r} line from child; stderr: {proc.stderr.read() if proc.poll() is not None else ''}")


def test_pub_sub_between_processes(spawn):
    listener = spawn("listener", "5", "30")
    _wait_line(listener, "ready")
    talker = spawn("talker", "30")
    _wait_line(talker, "ready")
    got = [_wait_line(listener, "got ") for _ in range(5)]
    assert all(g.startswith("got hello ") for g in got)
    assert listener.wait(timeout=10) == 0


def test_topic_list_echo_hz_node_list(spawn):
    talker = spawn("talker", "40")
    _wait_line(talker, "ready")
    types = topic_types(wait=1.5)
    assert types["/lca/reference"] == ["lca_msgs/msg/Reference"]
    assert types["/chatter"] == ["std_msgs/msg/String"]
    out = io.StringIO()
    assert "/lca/reference" in topic_list(wait=0.5, show_types=True, file=out)
    assert "/lca/reference [lca_msgs/msg/Reference]" in out.getvalue()

    out = io.StringIO()
    msgs = topic_echo("/lca/reference", once=True, timeout=10, file=out)
    assert len(msgs) == 1 and msgs[0].solve_id == 7
    text = out.getvalue()
    assert text.endswith("---\n")
    assert "solve_id: 7\n" in text and "frame_id: map\n" in text and "r:\n- 1.0\n- 2.0\n" in text

    out = io.StringIO()
    assert len(topic_echo("/chatter", count=3, timeout=10, file=out)) == 3
    assert out.getvalue().count("---\n") == 3 and "data: hello" in out.getvalue()

    out = io.StringIO()
    rate = topic_hz("/chatter", duration=2.5, file=out)
    assert rate is not None and 15.0 < rate < 25.0
    assert "average rate:" in out.getvalue() and "window:" in out.getvalue()

    out = io.StringIO()
    assert "/lca/talker" in node_list(wait=1.0, file=out)
    assert "/lca/talker\n" in out.getvalue()

    talker.terminate()  # clean exit: the participant leaves, its node disappears
    assert talker.wait(timeout=10) == 0
    assert "/lca/talker" not in node_list(wait=1.0)


def test_wire_conventions_user_data_and_gids(spawn):
    """typehash in USER_DATA, enclave in participant USER_DATA, GIDs = DDS GUIDs."""
    talker = spawn("talker", "40")
    _wait_line(talker, "ready")
    ctx = get_context()
    pubs = BuiltinDataReader(ctx.participant, BuiltinTopicDcpsPublication)
    parts = BuiltinDataReader(ctx.participant, BuiltinTopicDcpsParticipant)
    time.sleep(1.5)
    eps = [e for e in pubs.read(N=1000) if e.sample_info.valid_data]
    refs = [e for e in eps if e.topic_name == "rt/lca/reference"]
    assert refs
    for ref in refs:
        assert ref.type_name == "lca_msgs::msg::dds_::Reference_"
        assert ref.qos[Policy.Userdata].data == f"typehash={type_hash(Reference)};".encode()
    infos = [e for e in eps if e.topic_name == "ros_discovery_info"]
    assert infos
    for info in infos:
        assert info.type_name == "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
        assert info.qos[Policy.Durability] == Policy.Durability.TransientLocal
    owners = {ref.participant_key for ref in refs}
    ppants = [p for p in parts.read(N=1000) if p.sample_info.valid_data and p.key in owners]
    assert ppants and all(p.qos[Policy.Userdata].data == b"enclave=/;" for p in ppants)

    # The talker's ros_discovery_info lists node /lca/talker with its writers' GUIDs.
    reader = DataReader(ctx.participant, ctx.topic("ros_discovery_info", ParticipantEntitiesInfo),
                        qos=to_dds_qos(QoSProfile(depth=0, transient_local=True)))
    ref_keys = {ref.key.bytes: ref for ref in refs}
    deadline = time.monotonic() + 5
    match = None
    while match is None and time.monotonic() < deadline:
        for s in reader.take(N=100):
            if not s.sample_info.valid_data:
                continue
            for node in s.node_entities_info_seq:
                writers = {bytes(g.data) for g in node.writer_gid_seq}
                if (node.node_namespace, node.node_name) == ("/lca", "talker") \
                        and writers & set(ref_keys):
                    match = (s, writers)
        time.sleep(0.05)
    assert match is not None, "no ros_discovery_info listing /lca/talker and its writer"
    info_sample, writers = match
    (ref,) = [ref_keys[g] for g in writers if g in ref_keys]
    assert bytes(info_sample.gid.data) == ref.participant_key.bytes  # participant GID = GUID
    chatter = [e for e in eps if e.topic_name == "rt/chatter" and e.key.bytes in writers]
    assert len(chatter) == 1


def test_bag_recorder_roundtrip(spawn, tmp_path):
    talker = spawn("talker", "40")
    _wait_line(talker, "ready")
    time.sleep(0.5)
    counts = record_bag(tmp_path / "all_lca", duration=1.5)
    assert counts.get("/lca/reference", 0) >= 10 and "/chatter" not in counts
    counts = record_bag(tmp_path / "chosen", topics=["/lca/reference", "/chatter"], duration=1.5)
    assert set(counts) == {"/lca/reference", "/chatter"}
    assert list((tmp_path / "chosen").glob("*.mcap"))
    assert bag_topics(tmp_path / "chosen") == {
        "/lca/reference": "lca_msgs/msg/Reference", "/chatter": "std_msgs/msg/String"}
    rows = list(read_bag(tmp_path / "chosen"))
    seen = {t for t, _, _ in rows}
    assert seen == {"/lca/reference", "/chatter"}
    assert len(rows) == sum(counts.values())
    refs = [m for t, _, m in rows if t == "/lca/reference"]
    assert refs[0].r == [1.0, 2.0, 3.0, 4.5] and refs[0].header.frame_id == "map"
    stamps = [s for _, s, _ in rows]
    assert stamps == sorted(stamps)


def test_latency_loopback(spawn):
    echo = spawn("echo", "60")
    _wait_line(echo, "ready")
    node = DDSNode("/lca/pinger")
    pub = node.create_publisher(Reference, "/ping")
    rtts: list[float] = []
    sent: dict[int, int] = {}
    node.create_subscription(Reference, "/pong",
                             lambda m: rtts.append(time.perf_counter_ns() - sent[m.iteration]))
    assert pub.wait_for_subscribers(1, timeout=10)
    time.sleep(0.5)  # let /pong match too
    deadline = time.monotonic() + 30
    for i in range(200):
        sent[i] = time.perf_counter_ns()
        pub.publish(Reference(header=make_header(), iteration=i, horizon=20, ref_dim=4,
                              r=[0.5] * 84))
        while len(rtts) <= i and time.monotonic() < deadline:
            node.spin_once(0.05)
    node.shutdown()
    assert len(rtts) == 200
    one_way_us = statistics.median(rtts) / 2 / 1e3
    print(f"\nloopback pub->sub one-way latency (median of RTT/2, 200 msgs): {one_way_us:.0f} us")
    assert one_way_us < 5000


def test_ring_measures_a_hop():
    """The benchmark's transport floor: three real processes, a finite positive time per hop."""
    from lca_ros.graph.ring import ring_hop_ms

    hop = ring_hop_ms(rounds=50)
    assert 0.0 < hop < 50.0
