"""Liveness (:mod:`lca_ros.graph.liveliness`) across processes: a node stopped (SIGSTOP) or stuck
in a callback is lost one lease after its last assertion, whatever a foreign writer on its topic
asserts; it is back when it runs again; a writer that leaves is lost too. With a message key
(issue 29) a loss is confirmed by the node's own signed signs of life: a foreign writer that
asserts once and falls silent changes nothing (logged once), replayed signs count for nothing,
the node's own writer leaving is a loss whatever foreign writers remain, and a node stopped
before its first sign is named though a foreign writer asserts for it."""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lca_ros.graph.auth import KEY_ENV, new_key, write_key
from lca_ros.graph.liveliness import Watch, assert_period, watched_by
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import LAUNCHER, NODES

ROOT = Path(__file__).resolve().parents[2]
LEASE_S = 1.0

#: a process with node ``/lca/<role>``'s liveliness writer (its message key: LCA_ROS_KEY_FILE's);
#: a callback sleeps ``stuck`` s once the file ``argv[3]`` exists; ``argv[5]`` "stop": it stops
#: itself (SIGSTOP) once its writer matched a reader, before its first sign of life
CHILD = """
import os, signal, sys, time
from lca_ros.graph.auth import key_from_env
from lca_ros.graph.liveliness import Alive
from lca_ros.graph.node import RosNode
role, lease, flag, stuck, how = sys.argv[1], float(sys.argv[2]), sys.argv[3], float(sys.argv[4]), sys.argv[5]
node = RosNode("/lca/" + role, key=key_from_env())
alive = Alive(node, role, lease)
def maybe_stuck():
    if os.path.exists(flag):
        os.remove(flag)
        time.sleep(stuck)
node.create_timer(0.05, maybe_stuck)
if how == "stop":  # once matched (discovery runs on Fast DDS's threads; no timer ran: no sign written)
    while alive.pub.get_subscription_count() < 1:
        time.sleep(0.05)
    time.sleep(1.0)
print("up", flush=True)
if how == "stop":
    os.kill(os.getpid(), signal.SIGSTOP)
while True:
    node.spin_once(0.1)
"""

#: a foreign participant (no key) with a writer on /lca/alive/planner, as the graph's QoS: it
#: asserts every 0.1 s ("assert"), or once right after it matched a reader and then never ("once"),
#: or ("replay") records the planner's signs of life off the wire and, once the file ``argv[3]``
#: exists, writes its last 5 again every 0.05 s
FOREIGN = """
import os, sys, time
from lca_ros.graph.msgs import message_class
from lca_ros.graph.node import RosNode
from lca_ros.graph.qos import to_rclpy
from lca_ros.graph.topics import alive_topic
lease, how, flag = float(sys.argv[1]), sys.argv[2], sys.argv[3]
node = RosNode("/lca/impostor")
t = alive_topic("planner")
pub = node.rclpy_node.create_publisher(message_class(t.type), t.name, to_rclpy(t.writer, lease))
kept = []
if how == "replay":
    node.rclpy_node.create_subscription(message_class(t.type), t.name, kept.append, to_rclpy(t.reader, lease))
while pub.get_subscription_count() < 1:
    node.spin_once(0.05)
time.sleep(0.5)
pub.assert_liveliness()
print("asserted", flush=True)
while True:
    if how == "assert":
        pub.assert_liveliness()
    if how == "replay" and os.path.exists(flag):
        for m in kept[-5:]:
            pub.publish(m)
    node.spin_once(0.1 if how != "replay" else 0.05)
"""


def _child(role: str, flag: Path, stuck: float = 0.0, key: Path | None = None, how: str = "run") -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), PYTHONUNBUFFERED="1")
    env.pop(KEY_ENV, None)
    if key is not None:
        env[KEY_ENV] = str(key)
    if role == "foreign":
        argv = [sys.executable, "-c", FOREIGN, str(LEASE_S), "assert" if how == "run" else how, str(flag)]
    else:
        argv = [sys.executable, "-c", CHILD, role, str(LEASE_S), str(flag), str(stuck), how]
    return subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def _until(node: RosNode, cond, timeout: float, what: str) -> float:
    """Spin ``node`` until ``cond()``; returns when (time.monotonic())."""
    deadline = time.monotonic() + timeout
    while not cond():
        node.spin_once(0.02)
        assert time.monotonic() < deadline, f"{what} within {timeout:g} s"
    return time.monotonic()


def _said(proc: subprocess.Popen, word: str) -> None:
    """Read ``proc``'s output up to its line ``word`` (lines before it, such as Fast DDS's own
    log lines on stdout, are passed over); AssertionError if it ends first."""
    seen = []
    for line in proc.stdout:
        if line.strip() == word:
            return
        seen.append(line)
    raise AssertionError(f"the child ended without saying {word!r}: {''.join(seen)[-2000:]}")


# The watching nodes depend on ``children``: they are shut down before the children are killed.
# (The other way round, this process's participant was destroyed right after a SIGKILL of its
# peers, one of them stopped: Fast DDS segfaulted in its shared-memory teardown, at
# rclpy's destroy_node, in four of nine runs of 30 such rounds; in none of six in this order.)
@pytest.fixture
def watcher(children):
    node = RosNode("/lca/launcher")
    changes = []
    watch = Watch(node, ["planner"], LEASE_S, on_change=lambda *a: changes.append(a))
    yield node, watch, changes
    node.shutdown()


@pytest.fixture
def keyed(tmp_path, children):
    """A watcher of the planner under a message key (the key file's path for the children)."""
    key = new_key()
    path = write_key(tmp_path / "graph.key", key)
    node = RosNode("/lca/launcher", key=key)
    changes = []
    watch = Watch(node, ["planner"], LEASE_S, on_change=lambda *a: changes.append(a))
    yield node, watch, changes, path
    node.shutdown()


def _spin(node: RosNode, watch: Watch, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        node.spin_once(0.02)
        watch.poll()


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
    assert "unauthenticated" in changes[-1][2]  # no key: a lapse is a loss as it always was, and says so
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
    assert watch.why["/lca/planner"].startswith(("its process exited: its liveliness writer left the graph",
                                                 "its liveliness lease (1 s) ran out: stopped or stuck"))


def test_a_node_ready_but_never_seen_alive_is_lost_after_a_lease(watcher, children, tmp_path):
    """A writer is alive to a reader only from its first assertion after they matched: a node stopped
    right after it said it is ready (before that assertion) never changes its liveliness. Expected
    (:meth:`Watch.expect`), it is lost a lease later; one whose assertions arrive is not."""
    node, watch, changes = watcher
    watch.expect("/lca/planner")  # said ready; no writer at all
    t0 = time.monotonic()
    t_lost = _until(node, lambda: watch.first_lost() == "/lca/planner", 10 * LEASE_S, "the silent planner lost")
    assert LEASE_S <= t_lost - t0 <= LEASE_S + 0.5, t_lost - t0
    assert changes[-1][:2] == ("/lca/planner", True) and "it never became alive" in changes[-1][2]
    children.append(_child("planner", tmp_path / "never"))  # a live one, expected again: seen, not lost
    _until(node, lambda: "/lca/planner" in watch.seen and "/lca/planner" not in watch.lost, 60, "the planner alive")
    watch.expect("/lca/planner")
    end = time.monotonic() + 2 * LEASE_S
    while time.monotonic() < end:
        node.spin_once(0.05)
        assert watch.first_lost() is None


# ---- issue 29: a loss is the node's, not a writer's -------------------------------------------------
def test_a_foreign_writer_that_asserts_once_and_falls_silent_changes_nothing(keyed, children, tmp_path):
    """The attack of issue 29: a foreign writer on the planner's topic asserts once and falls
    silent; its lease runs out (a not-alive change) while the planner runs on: not lost, the
    foreign writer's GID logged once."""
    node, watch, changes, key = keyed
    name = "/lca/planner"
    children.append(_child("planner", tmp_path / "never", key=key))
    _until(node, lambda: name in watch.seen, 60, "the planner's signs of life seen")
    lines = []
    node.get_logger().warn = lambda text, *a, **k: lines.append(text)  # (the watch's one line per foreign GID)
    children.append(_child("foreign", tmp_path / "never", how="once"))
    _said(children[-1], "asserted")
    t0 = time.monotonic()
    _until(node, lambda: watch.nodes[name].suspect is not None or time.monotonic() - t0 > 3 * LEASE_S, 10,
           "the lapse")
    _spin(node, watch, 3 * LEASE_S)  # long past the foreign writer's lease
    assert watch.first_lost() is None and not changes, (changes, watch.status(name))
    foreign = [line for line in lines if "a foreign writer on /lca/alive/planner" in line]
    assert len(foreign) == 1 and re.search(r"GID [0-9a-f.]+, node /lca/impostor", foreign[0]), lines
    assert "changes nothing" in foreign[0]
    assert watch.status(name)[0] == "alive"


@pytest.mark.parametrize("how", ["stop", "kill"])
def test_a_stopped_or_killed_node_is_lost_whatever_a_foreign_writer_asserts(keyed, children, tmp_path, how):
    """With a key: the planner's own writer lapses (a not-alive change, the trigger) and its signed
    signs of life stop: lost a lease after its last one, though a foreign writer asserts all along."""
    node, watch, changes, key = keyed
    name = "/lca/planner"
    children.append(_child("planner", tmp_path / "never", key=key))
    children.append(_child("foreign", tmp_path / "never"))
    _said(children[-1], "asserted")
    _until(node, lambda: name in watch.seen, 60, "the planner's signs of life seen")
    _spin(node, watch, 0.5)
    t_fault = time.monotonic()
    os.kill(children[0].pid, signal.SIGSTOP if how == "stop" else signal.SIGKILL)
    t_lost = _until(node, lambda: watch.first_lost() == name, 10 * LEASE_S, "the planner lost")
    assert t_lost - t_fault <= LEASE_S + 0.5, t_lost - t_fault
    assert "ran out and no signed sign of life came for" in watch.why[name], watch.why[name]
    if how == "stop":
        os.kill(children[0].pid, signal.SIGCONT)
        _until(node, lambda: watch.first_lost() is None, 10 * LEASE_S, "the planner back")
        assert changes[-1][:2] == (name, False)


def test_replayed_signs_of_life_count_for_nothing(keyed, children, tmp_path):
    """A foreign participant that replays the planner's own signed signs (recorded off the wire)
    after it stopped: refused (their numbers are not above the last), the planner lost as without them."""
    node, watch, _, key = keyed
    name = "/lca/planner"
    children.append(_child("planner", tmp_path / "never", key=key))
    replay = tmp_path / "replay"
    children.append(_child("foreign", replay, how="replay"))
    _said(children[-1], "asserted")
    _until(node, lambda: watch.first_lost() is None and name in watch.seen, 60, "the planner's signs of life seen")
    _spin(node, watch, 1.0)
    os.kill(children[0].pid, signal.SIGSTOP)
    replay.touch()
    t_stop, refused = time.monotonic(), watch.nodes[name].refused
    t_lost = _until(node, lambda: watch.first_lost() == name, 10 * LEASE_S, "the stopped planner lost")
    assert t_lost - t_stop <= LEASE_S + 0.5, t_lost - t_stop
    assert watch.nodes[name].refused > refused + 5


def test_its_own_writer_leaving_is_a_loss_whatever_foreign_writers_remain(keyed, children, tmp_path):
    """Today's counts hid a node's exit while a foreign writer was on its topic; its GID does not."""
    node, watch, _, key = keyed
    name = "/lca/planner"
    children.append(_child("planner", tmp_path / "never", key=key))
    children.append(_child("foreign", tmp_path / "never"))
    _said(children[-1], "asserted")
    _until(node, lambda: watch.first_lost() is None and name in watch.seen and watch.nodes[name].present, 60,
           "the planner's writer seen")
    os.killpg(children[0].pid, signal.SIGTERM)  # rclpy's handler: the participant says goodbye
    _until(node, lambda: watch.first_lost() == name, 30, "the planner gone")
    assert watch.why[name].startswith(("its process exited", "its liveliness lease (1 s) ran out and no signed")), \
        watch.why[name]


@pytest.mark.parametrize("key", [True, False], ids=["signed", "unsigned"])
def test_a_node_stopped_before_its_first_sign_is_named_behind_a_foreign_writer(keyed, watcher, children, tmp_path,
                                                                              key):
    """Issue 29, item 4: the expectation is met only by the node's own signs of life (signed, or
    without a key naming its own writer), not by anyone's assertions on its topic."""
    node, watch, changes, path = keyed if key else (*watcher, None)
    name = "/lca/planner"
    children.append(_child("foreign", tmp_path / "never"))
    _said(children[-1], "asserted")
    children.append(_child("planner", tmp_path / "never", key=path, how="stop"))
    _said(children[-1], "up")
    _until(node, lambda: watch.subs[0].get_publisher_count() == 2, 30, "both writers matched")
    watch.expect(name)  # (it said it is ready)
    t0 = time.monotonic()
    t_lost = _until(node, lambda: watch.first_lost() == name, 10 * LEASE_S, "the stopped planner lost")
    assert LEASE_S <= t_lost - t0 <= LEASE_S + 0.5, t_lost - t0
    assert "it never became alive" in watch.why[name], watch.why[name]
