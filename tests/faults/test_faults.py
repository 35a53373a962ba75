"""Issue 8, items 4 and 5 on real node processes: node faults (SIGKILL / SIGSTOP of each node at an
ADMM iteration and during MPC, SIGKILL of the launcher) and hostile input from a foreign
participant; one or two trials of each kind of ``lca-ros faults`` (lca_ros.faults.trials), plus
the exact attacks of the issue text."""

from __future__ import annotations

import json
import re
import signal
import threading
import time

import numpy as np
import pytest

from lca_ros import api
from lca_ros.api.launcher import launch
from lca_ros.faults import trials as T
from lca_ros.faults.hostile import KINDS, hostile_batches
from lca_ros.graph.bag import read_bag
from lca_ros.graph.qos import QOS_PROTOCOL
from lca_ros.graph.ratelog import RateLimitedLog
from lca_ros.graph.topics import TOPICS
from lca_ros.nodes import protocol as c
from lca_ros.nodes.summary import checked_summary

#: every topic of the graph by its table name, as its full name (in the default namespace)
TOP = {name: t.full() for name, t in TOPICS.items()}

pytestmark = [pytest.mark.graph, pytest.mark.timeout(600)]


_CONTEXTS: list = []


@pytest.fixture(scope="module")
def ctx(tmp_path_factory):
    c = T.Context.create(log_root=str(tmp_path_factory.mktemp("faults")))
    _CONTEXTS.append(c)
    yield c
    c.close()  # the serving graphs the input and forged-ids trials shared
    _CONTEXTS.remove(c)


@pytest.fixture(autouse=True)
def _one_graph_in_lca(request):
    """The serving graph the input and forged-ids trials share lives in /lca, where every other test
    here launches its own graph: it is stopped before a test that is not one of those trials."""
    if request.node.get_closest_marker("serving_graph") is None:
        for context in _CONTEXTS:
            context.close()
    yield


# ---- pure parts ------------------------------------------------------------------------------------
class _Logger:
    def __init__(self):
        self.lines = []

    def warn(self, text):
        self.lines.append(text)


def test_rate_limited_log_one_line_per_topic_and_reason():
    now = [0.0]
    log = RateLimitedLog(_Logger(), period=10.0, max_per_s=3, clock=lambda: now[0])
    for _ in range(1000):
        log.warn("/lca/dual", "Dual.v: expected 63 values")
    assert log.logger.lines == ["rejected a sample on /lca/dual: Dual.v: expected 63 values"]
    for i in range(10):  # many reasons at once: at most max_per_s lines in a second
        log.warn("/lca/reference", f"reason {i}")
    assert len(log.logger.lines) == 1 + 2
    now[0] = 11.0
    log.warn("/lca/dual", "Dual.v: expected 63 values")
    assert log.logger.lines[-1].endswith("(and 999 more since)")
    assert log.total == 1000 + 10 + 1


@pytest.mark.parametrize("text, why", [
    ("this is not {json", "not JSON"), ("[1, 2]", "not a JSON object"), ('{"steps": 1}', "no terminal_error"),
    ("[" * 100_000, "not JSON"), ('{"terminal_error": NaN}', "no success"),
])
def test_bad_summaries_are_refused(text, why):
    with pytest.raises(ValueError, match=why):
        checked_summary(text)


def test_a_real_summary_is_taken():
    s = {"terminal_error": None, "success": False, "rms_tracking_error": 0.1, "constraint_violations": 0,
         "max_violation": 0.0, "steps": 20, "mpc_solves": 1, "mpc_overruns": 0, "stop_reason": "finished",
         "non_finite": None, "x_final": [0.0, None, 1.0]}
    assert checked_summary(json.dumps(s)) == s
    with pytest.raises(ValueError, match="steps is bool"):
        checked_summary(json.dumps({**s, "steps": True}))


def test_hostile_batches_hold_1000_per_topic():
    p = api.resolve("unicycle", 0, 0).problem
    per_topic = {}
    for topic, _, _, _ in hostile_batches("nonfinite", p, 1000):
        per_topic[topic] = per_topic.get(topic, 0) + 1
    assert set(per_topic.values()) == {1000} and TOP["dual"] in per_topic and TOP["goal"] in per_topic
    assert len(hostile_batches("request_flood", p)) == 10_000


# ---- node faults (item 4) --------------------------------------------------------------------------
@pytest.mark.parametrize("name", T.ALL_NODES)
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGSTOP])
def test_node_fault_at_an_admm_iteration(ctx, name, sig):
    """The launcher exits 1 within node_timeout of the fault, naming the node and what it was
    doing; no process is left."""
    r = T.node_fault(ctx, np.random.default_rng(hash((name, sig)) % 2**32), 0, sig, mpc=False, name=name)
    assert r.survived, r.detail
    assert f"/lca/{name}" in r.detail and ("during solve 1" in r.detail or name == "plant"), r.detail


@pytest.mark.parametrize("name", ["planner", "dual"])
def test_layer_node_killed_during_mpc_the_plant_keeps_the_last_plan(ctx, name):
    r = T.node_fault(ctx, np.random.default_rng(7), 0, signal.SIGKILL, mpc=True, name=name)
    assert r.survived, r.detail
    assert "the plant kept executing the last plan (solve" in r.detail, r.detail


def test_stop_of_the_tracker_during_mpc(ctx):
    r = T.node_fault(ctx, np.random.default_rng(8), 0, signal.SIGSTOP, mpc=True, name="tracker")
    assert r.survived, r.detail


def test_a_bag_being_recorded_is_closed_and_readable_up_to_the_fault(ctx, tmp_path):
    bag = tmp_path / "bag"
    r = T.node_fault(ctx, np.random.default_rng(3), 0, signal.SIGKILL, mpc=False, name="tracker", record=str(bag))
    assert r.survived, r.detail
    k_fault = int(r.detail.split("iteration ")[1].split(":")[0])
    duals = [m.iteration for t, _, m in read_bag(bag, [TOP["dual"]])]
    assert duals[0] == 0 and max(duals) >= k_fault  # the Duals up to the fault
    assert sorted(duals) == list(range(max(duals) + 1))


def test_sigkill_of_the_launcher_nodes_exit_on_their_own(ctx):
    r = T.launcher_kill(ctx, np.random.default_rng(1), 0)
    assert r.survived, r.detail
    assert r.penalty_s <= T.NODE_TIMEOUT_S


# ---- hostile input (item 5) ------------------------------------------------------------------------
@pytest.mark.serving_graph
@pytest.mark.parametrize("kind", list(KINDS))
def test_hostile_input_is_survived_with_the_loopback_answer(ctx, kind):
    """1,000 samples per topic the nodes read (10,000 for the floods): no node dies, the answer
    is the loopback run's."""
    r = T.hostile_input(ctx, np.random.default_rng(11), 0, kind)
    assert r.survived, r.detail
    assert r.identical, r.detail


@pytest.mark.serving_graph
@pytest.mark.parametrize("authenticate", [True, False])
def test_bad_samples_are_logged_once_per_topic_and_reason(ctx, authenticate):
    """1,000 References one value short: one line (rate limited, within 10 s), naming the field
    where the nodes have no key, else refused as not authenticated before their content is read."""
    r = T.hostile_input(ctx, np.random.default_rng(12), 99, "length", authenticate=authenticate, fresh=True)
    assert r.survived and r.identical, r.detail
    with open(ctx.serving_log("input" if authenticate else "input-unsigned", "tracker")) as fh:  # (its own graph)
        text = fh.read()
    why = "not authenticated (no tag" if authenticate else "Reference.r"
    lines = [l for l in text.splitlines() if "rejected a sample on /lca/reference" in l and why in l]
    assert len(lines) == 1, lines
    assert authenticate or "not authenticated" not in text


@pytest.mark.parametrize("authenticate", [True, False])
def test_future_solve_id_does_not_hijack_mpc(tmp_path, authenticate):
    """The attack of the issue: one SolveRequest with solve id 2**64-2 during MPC made every
    later real request stale and re-planning stopped. Now re-solves go on (with a message key the
    forged requests are refused unread; without one they are foreign ones, served while the
    graph has none)."""
    p = api.resolve("unicycle", 0, 0).problem
    state = {}

    def inject(stop):
        from lca_ros.graph.node import RosNode

        node = RosNode("/lca_foreign/hijacker")
        pub = node.create_publisher(c.SolveRequest, TOP["solve_request"], QOS_PROTOCOL)
        node.create_subscription(c.PlantState, TOP["plant/state"], lambda m: state.setdefault("step", m.step)
                                 if m.step >= 10 else None)
        while not stop.is_set() and "step" not in state:
            node.spin_once(0.02)
        for sid in (2**64 - 2, 2**64 - 2, 2**63):  # a duplicate too
            pub.publish(c.request_msg(sid, np.asarray(p.x0, dtype=float) + 0.3, p.m))
        state["sent"] = time.monotonic()
        while not stop.is_set():
            node.spin_once(0.05)
        node.shutdown()

    stop = threading.Event()
    th = threading.Thread(target=inject, args=(stop,), daemon=True)
    th.start()
    try:
        out = launch("unicycle", mpc=True, overrides={"mpc_mode": "receding", "mpc_steps": 100, "node_timeout": 20,
                                                      "authenticate": authenticate}, log_dir=tmp_path, verbose=False)
    finally:
        stop.set()
        th.join(timeout=10)
    assert "sent" in state
    cl = out["closed_loop"]
    # re-planning went on after the attack (at step >= 10): real solves beyond the first 3 boundaries
    real = [s for s in out["graph"]["solves"] if s < 2**32]
    assert max(real) >= 10 and cl["mpc_solves"] >= 10, (real, cl)
    assert cl["steps"] == 100 and cl["success"], cl
    log = (tmp_path / "planner.log").read_text()
    if authenticate:
        assert "rejected a sample on /lca/solve_request: not authenticated (no tag" in log
    else:
        assert "duplicate solve id (not this graph's request)" in log


# ---- issue 20: forged requests, impostors ----------------------------------------------------------
@pytest.mark.serving_graph
@pytest.mark.parametrize("authenticate, index", [(True, 0), (True, 1), (True, 2), (False, 0), (False, 1)],
                         ids=["graph id 0", "a foreign graph id", "the graph's own id", "unsigned, graph id 0",
                              "unsigned, a foreign graph id"])
def test_forged_requests_with_the_plants_next_ids_do_not_stop_re_planning(ctx, authenticate, index):
    """Issue 20, item 1: three SolveRequests carrying the plant's next three solve ids, sent at
    step 50 of a receding MPC run, used to burn those ids (re-planning stopped for the rest of the
    run). Now: at most 5 overruns more than without them, a terminal error within twice its, every
    step run; with a message key all three are refused unread, without one the graph's own
    requests are told apart by graph_id before the duplicate rule (a forgery with the graph's own
    id needs the key to refuse: only the signed runs try it)."""
    r = T.forged_requests(ctx, np.random.default_rng(20 + index), index, authenticate=authenticate)
    assert r.survived, r.detail
    assert "3 sent at step 50" in r.detail, r.detail


@pytest.mark.parametrize("name, authenticate", [("plant", True), ("planner", True), ("tracker", True),
                                                ("dual", True), ("plant", False), ("planner", False)])
def test_a_stopped_node_is_named_whatever_an_impostor_asserts(ctx, name, authenticate):
    """Issue 20, items 2-3: SIGSTOP of a node during MPC while a foreign process asserts that
    node's DDS liveliness (and, for the plant, publishes PlantStates at 50 Hz, which reach the
    launcher without a key): named within node_timeout (3 s), exit 1, no process left, no hang."""
    r = T.node_fault(ctx, np.random.default_rng(30), 0, signal.SIGSTOP, mpc=True, name=name, impostor=True,
                     authenticate=authenticate)
    assert r.survived, r.detail
    assert f"node /lca/{name} lost (" in r.detail, r.detail  # issue 29, item 2: what was seen
    if authenticate:  # the lapse confirmed by the node's own signed signs of life stopping
        assert "ran out and no signed sign of life came for" in r.detail or "it never became alive" in r.detail
    else:
        assert "unauthenticated" in r.detail, r.detail
    named = float(re.search(r"named ([\d.]+) s after the fault", r.detail).group(1))
    assert named <= T.NODE_TIMEOUT_S + 0.5, r.detail  # a lease after the last assertion (and a spin of the launcher)
    if name == "plant":  # the impostor's states (steps from 10,001) reached the launcher only without a key
        step = int(re.search(r"the plant at step (\d+)", r.detail).group(1))
        assert (step > 10_000) != authenticate, r.detail


# ---- issue 29: a foreign writer's lapse, trial time limits ---------------------------------------------
@pytest.mark.parametrize("index", [1, 3], ids=["tracker", "plant"])
def test_a_foreign_writer_that_asserts_once_and_falls_silent_stops_nothing(ctx, index):
    """Issue 29: a foreign writer on /lca/alive/tracker asserts once during receding MPC and falls
    silent (its lease runs out while the graph runs; it used to end the launch, exit 1, naming the
    healthy tracker): the launch returns the graph's own result, every step run, the foreign
    writer logged once by a watcher of the tracker."""
    r = T.foreign_lapse(ctx, np.random.default_rng(40), index)
    assert r.survived, r.detail
    assert "asserted once at step" in r.detail and "foreign writer logged 1 time(s)" in r.detail, r.detail


def test_a_trial_past_its_time_limit_is_a_failed_trial_and_what_it_started_is_stopped():
    """Issue 29, item 4: a hung trial (here: one that starts a process and waits) is a failed trial
    with its reason after its limit, its processes stopped; one that raises is a failed one too."""
    import subprocess

    from lca_ros.faults.report import run_trial

    started = []

    def hangs(ctx, rng, index):
        started.append(subprocess.Popen(["sleep", "60"], start_new_session=True))
        time.sleep(60)

    t0 = time.monotonic()
    r = run_trial(hangs, None, None, 3, limit_s=1.0, grace_s=0.5)
    assert time.monotonic() - t0 < 5
    assert not r.survived and "did not end within its time limit of 1 s" in r.detail, r.detail
    assert started[0].wait(timeout=5) == -signal.SIGKILL

    def raises(ctx, rng, index):
        raise RuntimeError("the impostor did not start: no output")

    r = run_trial(raises, None, None, 4, limit_s=5.0)
    assert not r.survived and "RuntimeError: the impostor did not start" in r.detail, r.detail
    assert T.TRIAL_LIMIT_S["loss-30"] > T.DEFAULT_TRIAL_LIMIT_S > 0
