"""DDS liveliness (:mod:`lca_ros.graph.liveliness`) across processes: a node stopped (SIGSTOP) or
stuck in a callback is lost one lease after its last assertion, whatever a foreign writer on its
topic asserts; it is back when it runs again; a writer that leaves is lost too."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lca_ros.graph.liveliness import Watch, assert_period, watched_by
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import LAUNCHER, NODES

ROOT = Path(__file__).resolve().parents[2]
LEASE_S = 1.0

#: a process with node ``/lca/<role>``'s liveliness writer; a callback sleeps ``stuck`` s once the
#: file ``argv[3]`` exists
CHILD = """
import os, sys, time
from lca_ros.graph.liveliness import Alive
from lca_ros.graph.node import RosNode
role, lease, flag, stuck = sys.argv[1], float(sys.argv[2]), sys.argv[3], float(sys.argv[4])
node = RosNode("/lca/" + role if role != "foreign" else "/lca/impostor")  # (its topic: /lca/alive/planner)
Alive(node, "planner" if role == "foreign" else role, lease)
def maybe_stuck():
    if os.path.exists(flag):
        os.remove(flag)
        time.sleep(stuck)
node.create_timer(0.05, maybe_stuck)
print("up", flush=True)
while True:
    node.spin_once(0.1)
"""


def _child(role: str, flag: Path, stuck: float = 0.0) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    return subprocess.Popen([sys.executable, "-c", CHILD, role, str(LEASE_S), str(flag), str(stuck)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)


def _until(node: RosNode, cond, timeout: float, what: str) -> float:
    """Spin ``node`` until ``cond()``; returns when (time.monotonic())."""
    deadline = time.monotonic() + timeout
    while not cond():
        node.spin_once(0.02)
        assert time.monotonic() < deadline, f"{what} within {timeout:g} s"
    return time.monotonic()


@pytest.fixture
def watcher():
    node = RosNode("/lca/launcher")
    changes = []
    watch = Watch(node, ["planner"], LEASE_S, on_change=lambda *a: changes.append(a))
    yield node, watch, changes
    node.shutdown()


@pytest.fixture
def children():
    procs = []
    yield procs
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGCONT)
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait()
        p.stdout.close()


def test_who_watches_whom():
    assert watched_by(LAUNCHER) == NODES
    assert watched_by("plant") == ("planner", "tracker", "dual")
    assert "planner" not in watched_by("planner") and "plant" in watched_by("planner")
    assert assert_period(30.0) == 0.25 and assert_period(1.0) == 0.125


@pytest.mark.parametrize("foreign", [False, True], ids=["alone", "with a foreign writer asserting"])
def test_a_stopped_node_is_lost_within_its_lease_and_back_when_continued(watcher, children, tmp_path, foreign):
    node, watch, changes = watcher
    name = "/lca/planner"
    children.append(_child("planner", tmp_path / "never"))
    if foreign:  # a foreign participant's writer on the planner's topic, asserting all along
        children.append(_child("foreign", tmp_path / "never"))
    _until(node, lambda: watch.subs[0].get_publisher_count() == len(children) and name in watch.seen, 60,
           "the planner's liveliness seen")
    t_stop = time.monotonic()
    os.kill(children[0].pid, signal.SIGSTOP)
    t_lost = _until(node, lambda: name in watch.lost, 10 * LEASE_S, "the stopped planner lost")
    assert t_lost - t_stop <= LEASE_S + 0.5, t_lost - t_stop  # a lease after its last assertion
    assert changes[-1][:2] == (name, True) and "lease (1 s) ran out" in changes[-1][2]
    os.kill(children[0].pid, signal.SIGCONT)
    _until(node, lambda: name not in watch.lost, 10 * LEASE_S, "the planner back")
    assert changes[-1][:2] == (name, False)


def test_a_node_stuck_in_a_callback_is_lost(watcher, children, tmp_path):
    """Fast DDS's own threads run on while the node's executor is stuck: MANUAL_BY_TOPIC still
    falls silent (AUTOMATIC would not)."""
    node, watch, _ = watcher
    flag = tmp_path / "stick"
    children.append(_child("planner", flag, stuck=4 * LEASE_S))
    _until(node, lambda: "/lca/planner" in watch.seen, 60, "the planner's liveliness seen")
    flag.touch()
    _until(node, lambda: not flag.exists(), 10, "the planner stuck")
    t_stuck = time.monotonic()
    t_lost = _until(node, lambda: "/lca/planner" in watch.lost, 10 * LEASE_S, "the stuck planner lost")
    assert t_lost - t_stuck <= LEASE_S + 0.5
    _until(node, lambda: "/lca/planner" not in watch.lost, 10 * LEASE_S, "the planner back after the callback")


def test_a_writer_that_leaves_is_lost(watcher, children, tmp_path):
    node, watch, _ = watcher
    children.append(_child("planner", tmp_path / "never"))
    _until(node, lambda: "/lca/planner" in watch.seen, 60, "the planner's liveliness seen")
    os.killpg(children[0].pid, signal.SIGTERM)  # rclpy's handler: the participant says goodbye
    _until(node, lambda: "/lca/planner" in watch.lost, 30, "the planner gone")
    assert watch.why["/lca/planner"] in ("its liveliness writer left the graph",
                                         "its liveliness lease (1 s) ran out: stopped or stuck")


def test_a_node_ready_but_never_seen_alive_is_lost_after_a_lease(watcher, children, tmp_path):
    """A writer is alive to a reader only from its first assertion after they matched: a node stopped
    right after it said it is ready (before that assertion) never changes its liveliness. Expected
    (:meth:`Watch.expect`), it is lost a lease later; one whose assertions arrive is not."""
    node, watch, changes = watcher
    watch.expect("/lca/planner")  # said ready; no writer at all
    t0 = time.monotonic()
    t_lost = _until(node, lambda: watch.first_lost() == "/lca/planner", 10 * LEASE_S, "the silent planner lost")
    assert LEASE_S <= t_lost - t0 <= LEASE_S + 0.5, t_lost - t0
    assert changes[-1][:2] == ("/lca/planner", True) and "none of its liveliness assertions arrived" in changes[-1][2]
    children.append(_child("planner", tmp_path / "never"))  # a live one, expected again: seen, not lost
    _until(node, lambda: "/lca/planner" in watch.seen and "/lca/planner" not in watch.lost, 60, "the planner alive")
    watch.expect("/lca/planner")
    end = time.monotonic() + 2 * LEASE_S
    while time.monotonic() < end:
        node.spin_once(0.05)
        assert watch.first_lost() is None
