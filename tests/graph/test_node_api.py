"""Node API in one process (timers, parameters, logger, args), on the loopback context."""

from __future__ import annotations

import io
import os
import re
import time
from pathlib import Path

import pytest

from lca_ros.graph import DDSNode, Logger, String, get_context, parse_ros_args
from lca_ros.graph.config import participant_config_xml


@pytest.mark.graph
@pytest.mark.timeout(30)
def test_context_applies_loopback_config():
    ctx = get_context()
    assert ctx.config_xml == participant_config_xml()
    assert '<NetworkInterface name="lo"/>' in ctx.config_xml
    assert os.environ["CYCLONEDDS_URI"] == ctx.config_xml
    assert len(ctx.gid) == 16


@pytest.mark.graph
@pytest.mark.timeout(30)
def test_timer_parameters_and_local_pubsub():
    node = DDSNode("/lca/unit", parameter_overrides={"rate": 50.0})
    assert node.full_name == "/lca/unit" and node.namespace == "/lca" and node.name == "unit"
    assert node.declare_parameter("rate", 10.0) == 50.0
    assert node.declare_parameter("horizon", 20) == 20
    assert node.get_parameter("horizon") == 20
    with pytest.raises(KeyError, match="not declared"):
        node.get_parameter("nope")
    got = []
    pub = node.create_publisher(String, "chatter_unit")  # relative -> /lca/chatter_unit
    assert pub.topic == "/lca/chatter_unit"
    node.create_subscription(String, "/lca/chatter_unit", lambda m: got.append(m.data))
    ticks = []
    node.create_timer(0.02, lambda: (ticks.append(time.monotonic()), pub.publish(String(data="x"))))
    deadline = time.monotonic() + 5
    while len(got) < 5 and time.monotonic() < deadline:
        node.spin_once(0.1)
    assert len(got) >= 5 and len(ticks) >= 5
    periods = [b - a for a, b in zip(ticks, ticks[1:])]
    assert 0.01 < sum(periods) / len(periods) < 0.04
    node.shutdown()
    assert node.spin_once(0.01) is False


@pytest.mark.graph
@pytest.mark.timeout(30)
def test_spin_once_times_out_without_events():
    node = DDSNode("/lca/idle")
    t0 = time.monotonic()
    assert node.spin_once(0.1) is False
    assert 0.08 < time.monotonic() - t0 < 1.0
    with pytest.raises(TypeError, match="expects std_msgs/msg/String"):
        node.create_publisher(String, "/idle").publish(object())
    node.shutdown()


def test_logger_format():
    out = io.StringIO()
    log = Logger("lca.planner", stream=out)
    log.info("hello")
    log.debug("hidden")
    log.warn("careful")
    lines = out.getvalue().splitlines()
    assert re.fullmatch(r"\[INFO\] \[\d+\.\d{9}\] \[lca\.planner\]: hello", lines[0])
    assert lines[1].startswith("[WARN]") and len(lines) == 2


def test_parse_ros_args():
    argv = ["prog", "--ros-args", "-p", "rho:=2.5", "-p", "name:=abc", "--param", "on:=true"]
    assert parse_ros_args(argv) == {"rho": 2.5, "name": "abc", "on": True}
    assert parse_ros_args(["prog"]) == {}


def test_graph_does_not_import_core():
    import subprocess
    import sys

    code = "import sys, lca_ros.graph; print(any(m.startswith('lca_ros.core') for m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"
