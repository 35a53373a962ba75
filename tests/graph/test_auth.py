"""Message authentication (:mod:`lca_ros.graph.auth`): tags that survive the wire, bind the topic
and the content, key files, and a keyed node that hands its callbacks only authentic samples."""

from __future__ import annotations

import hashlib
import hmac
import os
import time

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from lca_ros.graph.auth import KEY_ENV, TAG_SEP, Authenticator, key_from_env, new_key, read_key, write_key
from lca_ros.graph.msgs import message_class
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import TOPICS

Dual = message_class("lca_msgs/msg/Dual")
String = message_class("std_msgs/msg/String")
Header = message_class("std_msgs/msg/Header")


def _dual(sid=3, k=2, v=None):
    v = np.linspace(-1.0, 2.0, 9) if v is None else v
    return Dual(header=Header(frame_id="map"), solve_id=sid, iteration=k, horizon=2, ref_dim=3, v=v.tolist(),
                input_dim=0, rho=0.5, primal_residual=1e-3, dual_residual=2e-3, converged=False, finished=False)


def _wire(msg):
    return deserialize_message(serialize_message(msg), type(msg))


def test_a_signed_message_verifies_after_the_wire_and_comes_back_bare():
    a = Authenticator(new_key())
    m = a.sign(_dual(), "/lca/dual")
    frame, _, tag = m.header.frame_id.rpartition(TAG_SEP)
    assert frame == "map" and len(tag) == 64
    got = _wire(m)
    assert a.check(got, "/lca/dual") is None and got.header.frame_id == "map"
    assert a.sign(got, "/lca/dual").header.frame_id == m.header.frame_id  # signing again replaces the tag


def test_the_tag_is_an_hmac_sha256_under_the_key():
    key = new_key()
    a, b = Authenticator(key), Authenticator(new_key())
    m = a.sign(_dual(), "/lca/dual")
    tag = m.header.frame_id.rpartition(TAG_SEP)[2]
    assert b.check(_wire(m), "/lca/dual").startswith("not authenticated (a wrong tag")
    other = Authenticator(key).sign(_dual(), "/lca/dual")
    assert other.header.frame_id.rpartition(TAG_SEP)[2] == tag  # deterministic: the key and the content only
    assert tag != hmac.new(key, b"", hashlib.sha256).hexdigest()


@pytest.mark.parametrize("change", ["v", "iteration", "rho", "stamp", "topic"])
def test_any_change_fails_the_check(change):
    a = Authenticator(new_key())
    m = _wire(a.sign(_dual(), "/lca/dual"))
    topic = "/lca/dual"
    if change == "v":
        v = list(m.v)
        v[4] = np.nextafter(v[4], 10.0)
        m.v = v
    elif change == "iteration":
        m.iteration += 1
    elif change == "rho":
        m.rho = 0.25
    elif change == "stamp":
        m.header.stamp.nanosec += 1
    else:
        topic = "/lca/solution/reference"  # a sample moved to another topic
    frame = m.header.frame_id
    assert a.check(m, topic).startswith("not authenticated (a wrong tag")
    assert m.header.frame_id == frame  # a refused sample is left as it came


def test_unsigned_and_malformed_tags_are_refused():
    a = Authenticator(new_key())
    assert a.check(_dual(), "/lca/dual").startswith("not authenticated (no tag")
    m = _dual()
    m.header.frame_id = "map" + TAG_SEP + "zz" * 32
    assert a.check(m, "/lca/dual").startswith("not authenticated (no tag")


def test_a_string_carries_its_tag_in_its_data():
    a = Authenticator(new_key())
    text = '{"steps": 20, "note": "a # and ' + TAG_SEP + ' inside"}'
    m = _wire(a.sign(String(data=text), "/lca/plant/summary"))
    assert m.data.startswith(text + TAG_SEP)
    assert a.check(m, "/lca/plant/summary") is None and m.data == text
    assert a.check(String(data=text), "/lca/plant/summary").startswith("not authenticated")


def test_key_files(tmp_path):
    key = new_key()
    path = write_key(tmp_path / "graph.key", key)
    assert (path.stat().st_mode & 0o777) == 0o600 and read_key(path) == key
    assert key_from_env({KEY_ENV: str(path)}) == key and key_from_env({}) is None
    with pytest.raises(FileExistsError):
        write_key(path, key)
    os.chmod(path, 0o640)
    with pytest.raises(ValueError, match="open to others .mode 640.; chmod 600 it"):
        read_key(path)
    short = tmp_path / "short.key"
    short.write_text("abcd\n")
    os.chmod(short, 0o600)
    with pytest.raises(ValueError, match="expected 64 hex digits"):
        read_key(short)
    with pytest.raises(ValueError, match="cannot read the key"):
        key_from_env({KEY_ENV: str(tmp_path / "missing.key")})


def test_a_keyed_node_takes_only_authentic_samples():
    """Over DDS (one process): the keyed reader's callback gets the samples of a writer with the
    same key, tag stripped, and none of an unkeyed or other-keyed writer's; each refusal counts."""
    key = new_key()
    topic = TOPICS["dual"]
    reader = RosNode("/lca_auth_test/reader", key=key)
    writers = {"same": RosNode("/lca_auth_test/same", key=key), "none": RosNode("/lca_auth_test/none"),
               "other": RosNode("/lca_auth_test/other", key=new_key())}
    got = []
    sub = reader.subscription(topic, got.append)
    pubs = {k: n.publisher(topic) for k, n in writers.items()}
    try:
        deadline = time.monotonic() + 20
        while sub.get_publisher_count() < 3 or any(p.get_subscription_count() < 1 for p in pubs.values()):
            reader.spin_once(0.05)
            assert time.monotonic() < deadline, "no match"
        for i, name in enumerate(("none", "other", "same", "none")):
            pubs[name].publish(_dual(sid=10 + i))
        while len(got) + reader.unauthentic < 4 and time.monotonic() < deadline:
            reader.spin_once(0.05)
        assert [int(m.solve_id) for m in got] == [12] and got[0].header.frame_id == "map"
        assert reader.unauthentic == 3
    finally:
        for n in (reader, *writers.values()):
            n.shutdown()
