"""The node graph reproduces the in-process ADMM loop; closed loop, MPC, bags, malformed input.

The reference is ``solve_admm``'s layered loop (``fused=False``): the graph runs the same three
layer objects with the same arithmetic, so states agree to 1e-9 (bit for bit in practice) and
the iteration counts are equal.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from answers import assert_same_answer

from lca_ros import api
from lca_ros.api.launcher import launch
from lca_ros.graph.auth import TAG_SEP
from lca_ros.graph.bag import bag_topics, read_bag
from lca_ros.graph.node import RosNode
from lca_ros.graph.qos import QOS_PROTOCOL
from lca_ros.graph.topics import TOPICS, recorded
from lca_ros.nodes import protocol as c

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in TOPICS.items()}

pytestmark = [pytest.mark.graph, pytest.mark.timeout(400)]


def _reference(target, overrides=None):
    spec = api.resolve(target, 0, 0, {**(overrides or {}), "fused": False})
    return api.summary(spec, api.solve(spec))


@pytest.fixture(scope="module")
def linear2d(tmp_path_factory):
    bag = tmp_path_factory.mktemp("bag") / "linear2d"
    return launch("linear2d", record=bag, verbose=False), bag


def test_linear2d_matches_in_process(linear2d):
    out, _ = linear2d
    ref = _reference("linear2d")
    assert ref["converged"]
    assert_same_answer(out, ref)
    cl = out["closed_loop"]
    assert cl["steps"] == 20 and cl["mpc_solves"] == 1 and cl["success"]
    # linear, noise-free, model = plant: the closed loop retraces the plan
    assert cl["rms_tracking_error"] < 1e-9
    assert cl["terminal_error"] == pytest.approx(out["terminal_error"], abs=1e-9)


def _bare(msg):
    """A bag's message with its tag taken off ``header.frame_id`` (:mod:`lca_ros.graph.auth`)."""
    frame, sep, _ = msg.header.frame_id.rpartition(TAG_SEP)
    assert sep and frame == "map", msg.header.frame_id  # every protocol message is signed
    msg.header.frame_id = frame
    return msg


def test_bag_has_every_topic(linear2d):
    """The recorder subscribes before any node starts and the plant waits for it: nothing is lost."""
    out, bag = linear2d
    topics = bag_topics(bag)
    expected = set(recorded()) - {T["goal"]}  # nobody publishes a goal in this run
    assert expected <= set(topics), sorted(expected - set(topics))
    assert topics[T["dual"]] == "lca_msgs/msg/Dual"
    counts = {}
    for topic, _, _ in read_bag(bag):
        counts[topic] = counts.get(topic, 0) + 1
    k = out["admm_iterations"]
    assert counts[T["solve_request"]] == 1
    # Dual(s, 0) and Trajectory(s, 0) (the tracker's initial iterate x^0, u^0) open the solve
    assert counts[T["reference"]] == k and counts[T["trajectory"]] == k + 1 and counts[T["dual"]] == k + 1
    assert counts[T["plant/state"]] == 20 and counts[T["plant/summary"]] == 1
    # the solution topics carry the final iteration's Reference and Trajectory, unchanged
    assert counts[T["solution/reference"]] == 1 and counts[T["solution/trajectory"]] == 1
    # (each signed for its own topic: the tags in header.frame_id differ)
    last = {t: _bare(m) for t, _, m in read_bag(bag) if t in (T["reference"], T["trajectory"]) and m.iteration == k}
    sol = {t: _bare(m) for t, _, m in read_bag(bag, [T["solution/reference"], T["solution/trajectory"]])}
    assert sol[T["solution/reference"]] == last[T["reference"]]  # generated messages compare field by field
    assert sol[T["solution/trajectory"]] == last[T["trajectory"]]
    np.testing.assert_array_equal(sol[T["solution/trajectory"]].x, np.ravel(out["x"]))


def test_recorder_gets_what_a_transient_local_writer_sent_before_it_matched(tmp_path):
    """The recorder reads the transient-local topics transient local: samples written before the
    writer has matched it still reach the bag (discovery is not symmetric: once the recorder's
    reader had matched the tracker, the tracker's writer had not yet matched the reader, and a
    bag of a whole solve held no Trajectory, seen in CI)."""
    from lca_ros.graph.bag import BagRecorder

    durable = {name for name, t in recorded().items() if t.durable}
    assert T["trajectory"] in durable and T["plant/state"] not in durable
    node = RosNode("/lca_test/early_writer")
    try:
        pub = node.create_publisher(c.String, "/lca_test/early", QOS_PROTOCOL)
        for i in range(3):  # nobody reads the topic yet
            pub.publish(c.String(data=f"sample {i}"))
        rec = BagRecorder(tmp_path / "bag", {"/lca_test/early": "std_msgs/msg/String"},
                          transient_local=["/lca_test/early"]).start()
        deadline = time.monotonic() + 20
        while rec.counts["/lca_test/early"] < 3 and time.monotonic() < deadline:
            node.spin_once(0.05)
        counts = rec.stop()
    finally:
        node.shutdown()
    assert counts["/lca_test/early"] == 3
    assert [m.data for _, _, m in read_bag(tmp_path / "bag")] == ["sample 0", "sample 1", "sample 2"]


@pytest.mark.parametrize("variant", ["ours", "paper"])
def test_cartpole_matches_in_process(variant):
    """Both variants: over-relaxation and the spectral rule (two rho updates in 20 iterations)
    in the tracker and dual nodes, and the paper's loop."""
    ov = {"max_iters": 20, "variant": variant}
    out = launch("cartpole", overrides=ov, verbose=False)
    assert_same_answer(out, _reference("cartpole", ov))
    assert out["closed_loop"]["steps"] == 40


@pytest.mark.parametrize("target", ["unicycle-corridor", "unicycle-loworder-corridor-speed"])
def test_corridor_matches_in_process(target):
    """The constrained (cvxpy) planner path, and the input reference a = u (relaxed as r is):
    same iterations, same states."""
    out = launch(target, verbose=False)
    ref = _reference(target)
    assert_same_answer(out, ref)
    assert out["stop_reason"] == ref["stop_reason"]


@pytest.mark.parametrize("authenticate", [True, False])
def test_malformed_message_is_logged_and_dropped(tmp_path, authenticate):
    """A Reference with the wrong number of values is dropped (warn naming the field, or, with the
    launch's message key, as not authenticated); the solve still completes with the in-process answer."""
    spec = api.resolve("unicycle", 0, 0)
    p = spec.problem
    stop = threading.Event()

    def inject():
        node = RosNode("/lca/test_injector")
        pub = node.create_publisher(c.Reference, T["reference"], QOS_PROTOCOL)
        bad = c.Reference(header=c.make_header("map"), solve_id=1, iteration=1, horizon=p.N, ref_dim=p.q,
                          r=[0.0] * ((p.N + 1) * p.q - 1), input_dim=0, a=[], rho=1.0)
        while not stop.is_set():
            if pub.get_subscription_count() >= 2:  # the tracker and the dual
                pub.publish(bad)
            time.sleep(0.02)
        node.shutdown()

    th = threading.Thread(target=inject, daemon=True)
    th.start()
    try:
        out = launch("unicycle", log_dir=tmp_path, verbose=False, overrides={"authenticate": authenticate})
    finally:
        stop.set()
        th.join(timeout=5)
    assert_same_answer(out, _reference("unicycle"))
    log = (tmp_path / "tracker.log").read_text()
    if authenticate:
        assert "rejected a sample on /lca/reference: not authenticated (no tag" in log and "Reference.r" not in log
    else:
        assert "[WARN]" in log and "rejected a sample on /lca/reference: Reference" in log and "Reference.r" in log
        assert "no message key (LCA_ROS_KEY_FILE)" in log


def test_mpc_unicycle_with_noise_reaches_goal():
    out = launch("unicycle", overrides={"mpc_mode": "receding", "noise_std": 0.02, "noise_seed": 3}, mpc=True,
                 verbose=False)
    cl = out["closed_loop"]
    assert cl["steps"] == 40
    assert cl["mpc_solves"] >= 2
    assert cl["mpc_solves"] - 1 + cl["mpc_overruns"] <= 40 // 5  # one request per 5-step boundary
    assert cl["success"], cl
    assert len(out["graph"]["solves"]) == cl["mpc_solves"]


def test_mpc_plans_start_where_the_plant_will_be():
    """Every re-solve starts from the model's prediction of the state at the step its plan is first
    used, so on the model itself (no noise, a plant slow enough that no re-solve overruns) each
    plan is retraced exactly, re-solve after re-solve."""
    out = launch("unicycle", mpc=True, overrides={"mpc_mode": "receding", "mpc_every": 1, "plant_integrator": "model",
                                                 "plant_rate_hz": 5},  # 0.2 s a re-solve: none overruns under load
                 verbose=False)
    cl = out["closed_loop"]
    assert cl["mpc_overruns"] == 0 and cl["mpc_solves"] == cl["steps"] == 40  # the first + one per step but the last
    assert cl["rms_tracking_error"] < 1e-9, cl
    assert cl["success"], cl


def test_mpc_refuses_a_time_varying_problem():
    """(``mpc_mode=receding``) A receding horizon would re-solve linear2d's circle from its start at every step: refused
    before anything starts, naming what varies."""
    with pytest.raises(api.InputError, match="stage cost"):
        launch("linear2d", mpc=True, overrides={"mpc_mode": "receding"}, verbose=False)
    with pytest.raises(api.InputError, match="corridor"):
        launch("unicycle-corridor", mpc=True, overrides={"mpc_mode": "receding"}, verbose=False)


@pytest.mark.parametrize("budget, most", [({"mpc_max_iters": 2}, 2), ({"mpc_deadline": 1e-6}, 1)])
def test_mpc_re_solves_keep_to_their_budget(budget, most):
    """``mpc_max_iters`` caps each re-solve, ``mpc_deadline`` ends it at the last iteration that
    fits its time (here none fits: one iteration); the first solve converges."""
    out = launch("cartpole", mpc=True, overrides={"mpc_mode": "receding", "mpc_every": 4, "plant_integrator": "model",
                                                  "plant_rate_hz": 20,
                                                  "mpc_steps": 24, "mpc_deadline": 0, **budget}, verbose=False)
    solves = out["graph"]["solves"]
    assert out["converged"] and solves[1]["iterations"] == out["admm_iterations"] > 2
    later = [v["iterations"] for s, v in solves.items() if s > 1]
    assert len(later) == out["closed_loop"]["mpc_solves"] - 1 >= 3
    assert max(later) == most


def test_goal_message_starts_a_new_solve(tmp_path):
    """A PoseStamped on /lca/goal re-plans from the plant's current state; the run ends at it."""
    Pose, Point, Quat = c.Pose, c.Point, c.Quaternion
    stop, sent = threading.Event(), threading.Event()

    def send_goal():
        node = RosNode("/lca/test_goal")
        pub = node.create_publisher(c.PoseStamped, T["goal"])
        node.create_subscription(c.PlantState, T["plant/state"], lambda m: sent.set() if m.step >= 10 else None)
        while not stop.is_set() and not sent.is_set():
            node.spin_once(0.05)
        if sent.is_set():
            pub.publish(c.PoseStamped(header=c.make_header("map"), pose=Pose(
                position=Point(x=1.0, y=3.0, z=0.0), orientation=Quat(x=0.0, y=0.0, z=0.0, w=1.0))))
        time.sleep(1.0)
        node.shutdown()

    th = threading.Thread(target=send_goal, daemon=True)
    th.start()
    try:
        out = launch("unicycle", mpc=True, overrides={"mpc_mode": "receding", "mpc_steps": 250}, log_dir=tmp_path,
                     verbose=False)
    finally:
        stop.set()
        th.join(timeout=5)
    assert sent.is_set()
    assert "new goal [1.0, 3.0]" in (tmp_path / "plant.log").read_text()
    cl = out["closed_loop"]
    assert cl["success"], cl  # measured against the new goal


def test_bench_graph_reports_both_sides_of_one_run():
    """The benchmark's figures come from one launch and one in-process solve of the same problem."""
    from lca_ros.experiments.bench import bench_graph

    g = bench_graph("unicycle", mpc=True, overrides={"mpc_mode": "receding", "mpc_every": 5})
    assert g["admm_iterations"] == g["inprocess_iterations"]
    assert g["graph_ms_per_iter"] > 0 and g["inprocess_ms_per_iter"] > 0
    assert g["graph_over_inprocess"] == pytest.approx(g["graph_ms_per_iter"] / g["inprocess_ms_per_iter"])
    assert g["mpc_solves"] >= 2 and g["mpc_rate_hz"] > 0 and g["mpc_success"]
    assert g["mpc_mean_resolve_iterations"] >= 1


# nominal: in real time at 50 Hz, with the deadline rules; with model error or noise in lockstep
# (simulated time: each re-solve awaited), so that the answer does not depend on the machine's load
# (in real time at 25 Hz the noisy case once ended at 1.2, its re-solves cut short under CI load)
@pytest.mark.parametrize("plant", [{}, {"mismatch": {"m_p": 1.1}, "mpc_lockstep": True},
                                   {"noise_std": 0.01, "mpc_lockstep": True}],
                         ids=["nominal", "m_p x1.1", "noise 0.01"])
def test_shrinking_mpc_swings_the_cart_pole_up_against_the_rk4_plant(plant):
    """``--mpc`` (shrinking, the default) against the 10-substep RK4 plant: at the final time
    N = 40, then after the 1 s hold, within the success radius."""
    out = launch("cartpole-rk4", mpc=True, overrides={"plant_substeps": 10, **plant}, verbose=False)
    cl = out["closed_loop"]
    assert cl["steps"] == 40 + 10 and cl["mpc_solves"] >= 3, cl
    assert cl["success"] and cl["terminal_error"] <= 0.5, cl


def test_shrinking_mpc_runs_the_time_indexed_problems():
    """The circle of linear2d and the corridor, refused by a receding horizon, run under the
    shrinking one: several re-solves, the goal reached, the corridor counted in execution."""
    lin = launch("linear2d", mpc=True, verbose=False)["closed_loop"]
    assert lin["success"] and lin["mpc_solves"] >= 3 and lin["steps"] == 20 + 1, lin  # dt = 1 s: a 1-step hold
    cor = launch("unicycle-corridor", mpc=True, verbose=False)["closed_loop"]
    assert cor["success"] and cor["mpc_solves"] >= 3 and cor["steps"] == 20 + 10, cor
    assert cor["constraint_violations"] <= 5, cor


def test_shrinking_mpc_holds_the_corridor_on_the_rk4_plant_with_the_default_margin():
    """Through the graph (lockstep, so the same run however loaded the machine is): the plant's default
    mpc_margin tightens each re-solve's corridor by the largest model error it measured (the state's deviation
    from its plan's along the corridor's normals) and no step leaves it (with mpc_margin 0 the same run leaves
    it: tests/core/test_mpc.py), the goal still reached."""
    cor = launch("unicycle-corridor", mpc=True, overrides={"mpc_lockstep": True}, verbose=False)["closed_loop"]
    assert cor["constraint_violations"] == 0 and cor["success"] and cor["mpc_solves"] >= 3, cor
    assert 0.1 < cor["model_error"] < 0.2, cor  # measured 0.122 (in process the same; its one-step error 0.088)
