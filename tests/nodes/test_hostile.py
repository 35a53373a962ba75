"""Hostile input on the graph's topics (issue 8): the graph still returns the in-process answer
or names the right error, and no node crashes.

Each graph test runs :func:`lca_ros.api.launcher.launch` with an injector RosNode in a thread (as
``test_malformed_message_is_logged_and_dropped``), on the private loopback domain of conftest.
"""

from __future__ import annotations

import json
import math
import threading
import time

import numpy as np
import pytest

from lca_ros import api
from lca_ros.api import jsonsafe
from lca_ros.api.launcher import launch
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import TOPICS
from lca_ros.nodes import protocol as c
from lca_ros.nodes.protocol import MAX_GOAL_ABS, goal_rejected

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in TOPICS.items()}

pytestmark = [pytest.mark.graph, pytest.mark.timeout(400)]


def _with_injector(inject, *args, **kwargs) -> dict:
    """``launch(*args, **kwargs)`` while ``inject(node, stop)`` runs in a thread on its own RosNode."""
    stop = threading.Event()

    def run():
        node = RosNode("/lca/test_injector")
        try:
            inject(node, stop)
        finally:
            node.shutdown()

    th = threading.Thread(target=run, daemon=True)
    th.start()
    try:
        return launch(*args, **kwargs)
    finally:
        stop.set()
        th.join(timeout=10)


def _pose(x: float, y: float):
    return c.PoseStamped(header=c.make_header("map"), pose=c.Pose(
        position=c.Point(x=float(x), y=float(y), z=0.0), orientation=c.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))


# ---- item 3: non-finite rho, implausible goals, valid JSON -----------------------------------------
@pytest.mark.parametrize("rho", [math.inf, math.nan, -1.0, 0.0])
def test_non_finite_rho_is_refused(rho):
    p = api.resolve("unicycle", 0, 0).problem
    r = np.zeros((p.N + 1, p.q))
    with pytest.raises(ValueError, match="Reference.rho: must be finite and > 0"):
        c.parse_reference(c.reference_msg(1, 1, r, None, rho), p)
    with pytest.raises(ValueError, match="Dual.rho: must be finite and > 0"):
        c.parse_dual(c.dual_msg(1, 1, r, None, rho), p)


def test_goal_checks():
    p = api.resolve("unicycle", 0, 0).problem
    assert p.workspace is None
    assert goal_rejected(p, [1.0, 3.0]) is None
    assert "not finite" in goal_rejected(p, [math.nan, math.nan])
    assert "not finite" in goal_rejected(p, [math.inf, 0.0])
    assert "implausible" in goal_rejected(p, [1e6, -1e6])
    assert goal_rejected(p, [MAX_GOAL_ABS, -MAX_GOAL_ABS]) is None
    ws = p.replace(workspace=(np.array([-10.0, -10.0, -4.0]), np.array([10.0, 10.0, 4.0])))
    assert goal_rejected(ws, [9.0, -9.0]) is None
    assert "outside the workspace" in goal_rejected(ws, [11.0, 0.0])


def test_json_is_always_valid(capsys):
    s = {"a": math.inf, "b": [1.0, -math.inf, math.nan], "c": np.float64("nan"), "d": np.array([1.0, np.inf]),
         "e": True, "f": 3}
    text = jsonsafe.dumps(s)
    assert json.loads(text, parse_constant=lambda k: pytest.fail(f"{k} in JSON")) == {
        "a": None, "b": [1.0, None, None], "c": None, "d": [1.0, None], "e": True, "f": 3}
    from lca_ros.cli.common import emit_summary

    emit_summary({"converged": True, "terminal_error": math.inf}, True)
    out = capsys.readouterr().out
    assert json.loads(out, parse_constant=lambda k: pytest.fail(f"{k} in JSON")) == {
        "converged": True, "terminal_error": None}


def test_non_finite_and_far_goals_are_ignored(tmp_path):
    """Goals (NaN, NaN) and (1e6, -1e6) are logged and ignored: the run ends at the scenario's goal."""
    sent = threading.Event()

    def inject(node, stop):
        pub = node.create_publisher(c.PoseStamped, T["goal"])
        node.create_subscription(c.PlantState, T["plant/state"], lambda m: sent.set() if m.step >= 5 else None)
        while not stop.is_set() and not sent.is_set():
            node.spin_once(0.05)
        for _ in range(3):
            pub.publish(_pose(math.nan, math.nan))
            pub.publish(_pose(1e6, -1e6))
            time.sleep(0.1)
        time.sleep(1.0)

    out = _with_injector(inject, "unicycle", mpc=True, overrides={"mpc_mode": "receding", "mpc_steps": 120},
                         log_dir=tmp_path,
                         verbose=False)
    assert sent.is_set()
    log = (tmp_path / "plant.log").read_text()
    assert "ignored goal [nan, nan]: not finite" in log
    assert "ignored goal [1000000.0, -1000000.0]: implausible" in log
    assert "new goal" not in log
    cl = out["closed_loop"]
    assert cl["success"] and cl["steps"] == 120, cl
    assert math.isfinite(cl["terminal_error"])


# ---- issue 20, item 2: well-formed forgeries on the internal topics --------------------------------
def test_well_formed_forgeries_of_the_graphs_messages_are_refused(tmp_path):
    """A foreign participant publishes, from the graph's first request on, what would pass every
    check of content: a plausible plant summary, a converged final Dual of solve 1 at iteration 1
    and a solution (Reference, Trajectory) of solve 1 that plans to stay at the origin. Without a
    key each was obeyed (the summary printed as the result, the plan executed); with the launch's
    key none is taken: the answer is the in-process one and its closed loop reaches the goal."""
    from answers import assert_same_answer

    from lca_ros.graph.qos import QOS_LATCHED, QOS_PROTOCOL, QOS_READER

    spec = api.resolve("unicycle", 0, 0)
    p = spec.problem
    forged_summary = {"terminal_error": 0.0, "success": True, "rms_tracking_error": 0.0, "constraint_violations": 0,
                      "max_violation": 0.0, "steps": 20, "mpc_solves": 1, "mpc_overruns": 0, "stop_reason": "finished",
                      "non_finite": None, "x_final": [0.0, 0.0, 0.0]}
    zeros = np.zeros((p.N + 1, p.q))
    traj = c.Trajectory(header=c.make_header(), solve_id=1, iteration=1, horizon=p.N, state_dim=p.n, input_dim=p.m,
                        x=c.to_field(np.zeros((p.N + 1, p.n))), u=c.to_field(np.zeros((p.N, p.m))),
                        tracker_iterations=1, gain_type="ilqr", k_fb=c.to_field(np.zeros((p.N, p.m, p.n))), ff_dim=0,
                        k_ff=[], nu=[])
    forged = [("plant/summary", QOS_LATCHED, c.String(data=json.dumps(forged_summary))),
              ("dual", QOS_PROTOCOL, c.dual_msg(1, 1, zeros, None, 1.0, converged=True)),
              ("solution/reference", QOS_LATCHED, c.reference_msg(1, 1, zeros, None, 1.0)),
              ("solution/trajectory", QOS_LATCHED, traj)]
    sent = threading.Event()

    def inject(node, stop):
        pubs = [(node.create_publisher(type(m), T[name], qos), m) for name, qos, m in forged]
        node.create_subscription(c.SolveRequest, T["solve_request"], lambda m: sent.set(), QOS_READER)
        while not stop.is_set():
            node.spin_once(0.02)
            if sent.is_set():
                for pub, m in pubs:
                    pub.publish(m)

    out = _with_injector(inject, "unicycle", log_dir=tmp_path, verbose=False)
    assert sent.is_set()
    ref = api.summary(api.resolve("unicycle", 0, 0, {"fused": False}), api.solve(api.resolve("unicycle", 0, 0,
                                                                                             {"fused": False})))
    assert_same_answer(out, ref)
    cl = out["closed_loop"]
    assert cl["success"] and cl["steps"] == 20 and cl["terminal_error"] > 0.0, cl  # the plant's, not the forgery
    assert "rejected a sample on /lca/solution/trajectory: not authenticated" in (tmp_path / "plant.log").read_text()
