"""Logging under a flood stays bounded, the middleware's own lines included (issue 20, item 6).

Raw Duals whose ``v`` claims 2^31 elements fail in the Fast DDS type support, which prints
``sequence size exceeds remaining buffer`` per sample to stderr, below Python's logging: a node's
stderr is bounded as a whole (:mod:`lca_ros.graph.stderr_limit`).
"""

from __future__ import annotations

import os
import re
import signal
import struct
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message

from lca_ros.graph.node import RosNode
from lca_ros.graph.qos import QOS_PROTOCOL
from lca_ros.nodes import protocol as c

REPO = Path(__file__).resolve().parents[2]

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]

FLOOD = 3000


def oversized_dual() -> bytes:
    """A Dual's CDR with ``v``'s length field set to 2^31 (the seven doubles that follow stay)."""
    m = c.Dual(solve_id=1, iteration=1, horizon=1, ref_dim=3, v=[1.5] * 7)
    raw = serialize_message(m)
    v0 = struct.pack("<d", 1.5)
    i = next(k for k in range(len(raw)) if raw[k:k + 4] == struct.pack("<I", 7)  # the length, then v[0] (padded to 8)
             and v0 in (raw[k + 4:k + 12], raw[k + 8:k + 16]))
    return raw[:i] + struct.pack("<I", 2**31) + raw[i + 4:]


def test_stderr_limit_passes_a_burst_counts_the_rest_and_keeps_the_last_line():
    script = textwrap.dedent("""
        import os, sys, time
        from lca_ros.graph.stderr_limit import limit_stderr
        limit_stderr(rate=5, burst=5)
        for i in range(3000):
            os.write(2, b"flood %d\\n" % i)       # as a C library writes: below sys.stderr
        time.sleep(1.5)
        print("python line", file=sys.stderr)
        for i in range(20):
            os.write(2, b"more %d\\n" % i)
        os.write(2, b"the reason it failed\\n")
        sys.exit(3)
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                         env={**os.environ, "PYTHONPATH": str(REPO)})
    assert out.returncode == 3
    lines = out.stderr.splitlines()
    assert lines[:5] == [f"flood {i}" for i in range(5)], lines[:8]
    assert re.fullmatch(r"\[lca_ros\] dropped 2995 stderr lines in \d\.\d s \(last: flood 2999\)", lines[5]), lines[5]
    assert lines[-1] == "the reason it failed", lines[-3:]  # the latest line survives an empty bucket
    assert any(re.match(r"\[lca_ros\] dropped \d+ stderr lines", x) for x in lines[6:-1]), lines[6:]
    assert len(lines) < 5 + 1 + 8 + 3, lines


def test_a_flood_the_type_support_prints_about_is_bounded_in_the_node_log(cli, wait_stderr):
    proc = cli("run", "planner", "unicycle")
    wait_stderr(proc, r"started \(unicycle")
    node = RosNode("/lca/test_flood")
    try:
        pub = node.create_publisher(c.Dual, "/lca/dual", QOS_PROTOCOL)
        deadline = time.monotonic() + 60
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            node.spin_once(0.1)
        assert pub.get_subscription_count() >= 1, "the planner's Dual reader never matched"
        raw = oversized_dual()
        t0 = time.monotonic()
        for _ in range(FLOOD):
            pub.publish(raw)
        time.sleep(3.0)
        elapsed = time.monotonic() - t0
    finally:
        node.shutdown()
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    lines = err.splitlines()
    dropped = [int(m.group(1)) for m in re.finditer(r"\[lca_ros\] dropped (\d+) stderr lines", err)]
    said = sum(1 for x in lines if "sequence size exceeds remaining buffer" in x)
    # the flood was cut and counted (how many of the samples reached the node in the time given varies)
    assert dropped and sum(dropped) >= FLOOD // 3 and said <= 5 + 5 * (elapsed + 5), (said, dropped, lines[:20])
    assert len(lines) <= 5 + 5 * (elapsed + 5) + len(dropped) + 5, f"{len(lines)} lines in {elapsed:.1f} s"
    assert proc.returncode == 0, err[-2000:]
