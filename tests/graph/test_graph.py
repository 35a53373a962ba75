"""The rclpy graph layer on its own: wire bytes against an independent serializer (rosbags), type
hashes, ``--ros-args``, a node's pub/sub/timers/parameters, shutdown from a callback, the ring."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lca_ros.graph.arrays import to_field
from lca_ros.graph.bag import type_hash, typestore
from lca_ros.graph.msgs import TYPE_NAMES, message_class
from lca_ros.graph.node import RosNode, split_ros_args


def test_rclpy_bytes_equal_rosbags_serialization():
    """The CDR rclpy (rosidl's type support) puts on the wire is what rosbags, an independent
    implementation, makes of the same message: XCDR1 little endian with its 4-byte header, the same
    length, and each side decodes the other's to the same values (alignment padding is left
    uninitialised by Fast CDR, so the bytes themselves may differ there)."""
    from rclpy.serialization import deserialize_message, serialize_message

    D = message_class("lca_msgs/msg/Dual")
    store = typestore()
    T = store.types["lca_msgs/msg/Dual"]
    H, Tm = store.types["std_msgs/msg/Header"], store.types["builtin_interfaces/msg/Time"]
    v = np.linspace(-1.0, 2.0, 9)
    fields = dict(solve_id=2**40 + 3, iteration=7, horizon=2, ref_dim=3, input_dim=0, rho=0.375,
                  primal_residual=1e-3, dual_residual=2e-5, converged=True, finished=False, tracker_iterations=2,
                  oracle_calls=11, stop_reason="converged")
    theirs = bytes(store.serialize_cdr(T(header=H(stamp=Tm(sec=0, nanosec=0), frame_id="map"), v=v,
                                         w=np.zeros(0), **fields), "lca_msgs/msg/Dual"))
    ours = serialize_message(D(header=message_class("std_msgs/msg/Header")(frame_id="map"), v=to_field(v), **fields))
    assert ours[:4] == theirs[:4] == b"\x00\x01\x00\x00" and len(ours) == len(theirs)
    back = deserialize_message(theirs, D)
    assert list(back.v) == list(v) and all(getattr(back, k) == f for k, f in fields.items())
    mine = store.deserialize_cdr(ours, "lca_msgs/msg/Dual")
    assert np.array_equal(mine.v, v) and mine.header.frame_id == "map"
    assert all(getattr(mine, k) == f for k, f in fields.items())


@pytest.mark.parametrize("name", sorted(set(TYPE_NAMES.values())))
def test_type_hash_equals_rosbags(name):
    """The RIHS01 hash rosidl installed (what rmw matches endpoints by) equals rosbags' computation."""
    assert type_hash(name) == typestore().hash_rihs01(name)


def test_split_ros_args_delimits_them_as_rcl_does():
    argv = ["dual", "unicycle", "--ros-args", "-p", "rho:=2.5", "-r", "__ns:=/r1", "--", "--ic", "3", "--ros-args",
            "--log-level", "debug"]
    own, ros = split_ros_args(argv)
    assert own == ["dual", "unicycle", "--ic", "3"]
    assert ros == ["--ros-args", "-p", "rho:=2.5", "-r", "__ns:=/r1", "--ros-args", "--log-level", "debug"]
    assert split_ros_args(["prog", "--", "x"]) == (["prog", "--", "x"], [])  # a -- outside ROS arguments stays


def test_rcl_refuses_malformed_ros_args_in_one_line():
    """What rcl refuses (rclpy.init in a fresh process) is a ValueError of one line, without rcl's source lines."""
    code = ("from lca_ros.graph.node import init\ntry:\n    init(['--ros-args', '-p', 'rho'])\n"
            "except ValueError as e:\n    print(e)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert out.stdout.startswith("--ros-args: Couldn't parse parameter override rule: '-p rho'"), out
    assert "/project/src" not in out.stdout and len(out.stdout.splitlines()) == 1


def test_node_pubsub_timer_parameters_and_shutdown_in_a_callback():
    from std_msgs.msg import String

    node = RosNode("/lca_test/n1", parameter_overrides={"rate": 50})
    assert node.full_name == "/lca_test/n1"
    assert node.declare_parameter("rate", 10.0, "a rate", (0.0, 100.0)) == 50.0  # an int override, typed
    assert node.declare_parameter("mismatch", {}, "a mapping") == {}
    got, ticks = [], []
    sub = node.create_subscription(String, "/lca_test/chat", lambda m: got.append(m.data))
    pub = node.create_publisher(String, "/lca_test/chat")
    node.create_timer(0.02, lambda: ticks.append(1))
    deadline = time.monotonic() + 10
    while (len(got) < 3 or len(ticks) < 3) and time.monotonic() < deadline:
        if sub.get_publisher_count() >= 1:
            pub.publish(String(data="hi"))
        node.spin_once(0.05)
    assert got[:1] == ["hi"] and len(ticks) >= 3
    node.create_timer(0.01, node.shutdown)  # from inside a callback: no deadlock
    t = time.monotonic()
    while not node.is_shutdown and time.monotonic() - t < 5:
        node.spin_once(0.05)
    assert node.is_shutdown and not node.spin_once(0.01)


def test_graph_does_not_import_core():
    code = ("import sys, lca_ros.graph.node, lca_ros.graph.bag, lca_ros.graph.introspect, lca_ros.graph.params; "
            "print(any(m.startswith('lca_ros.core') for m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_ring_measures_a_hop():
    """The benchmark's transport floor: three real rclpy processes, a finite positive time per hop."""
    from lca_ros.experiments.ring import ring_hop_ms

    hop = ring_hop_ms(rounds=50)
    assert 0.0 < hop < 50.0


def test_a_parameter_request_whose_answer_is_lost_is_sent_again(monkeypatch):
    """A server drops the response to a client it has not discovered yet: the tools' parameter client
    asks again every ASK_AGAIN_S, takes the first answer, and gives up (exit 1) only at its timeout."""
    from types import SimpleNamespace

    from lca_ros.graph import params
    from lca_ros.graph.node import ASK_AGAIN_S

    clock = [0.0]
    monkeypatch.setattr(params.time, "monotonic", lambda: clock[0])
    client = object.__new__(params._Client)
    client.timeout, client.name = 5.0, "/lca/dual"
    client.node = SimpleNamespace(spin_once=lambda period: clock.__setitem__(0, clock[0] + period))
    sent = []

    def request(answered_from: int):
        def send():
            sent.append(clock[0])
            nth = len(sent)  # this request is answered if it is the answered_from-th or later
            return SimpleNamespace(done=lambda: nth >= answered_from, result=lambda: "answer")
        return send

    assert client.call(request(3)) == "answer"
    assert len(sent) == 3 and sent[1] - sent[0] == pytest.approx(ASK_AGAIN_S, abs=0.06)
    sent.clear()
    with pytest.raises(params.ParamError, match="did not answer within 5 s") as e:
        client.call(request(10**6))
    assert e.value.code == 1 and len(sent) == pytest.approx(5.0 / ASK_AGAIN_S, abs=1)
