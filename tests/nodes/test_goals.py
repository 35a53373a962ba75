"""The serving plant's goal policy, without DDS: start / wait / reject(reason) / cancel
(:mod:`lca_ros.nodes.goals`), and the checks of a goal's content."""

from __future__ import annotations

import math

import pytest

from lca_ros import api
from lca_ros.nodes.goals import QUEUE_LIMIT, GoalQueue, check_goal


def serving(limit: int = QUEUE_LIMIT) -> GoalQueue:
    q = GoalQueue(limit)
    q.serve()
    return q


def test_a_queue_rejects_every_goal_until_it_serves():
    q = GoalQueue()
    assert q.submit("a").action == "reject" and q.submit("a").reason == "unconfigured"
    q.serve()
    assert q.submit("a").action == "start" and q.executing == "a"


def test_goals_run_one_at_a_time_in_fifo_order():
    q = serving()
    assert [q.submit(g).action for g in "abc"] == ["start", "wait", "wait"]
    assert len(q) == 3
    assert q.finish("a") == "b" and q.executing == "b"
    assert q.finish("b") == "c"
    assert q.finish("c") is None and q.executing is None and len(q) == 0


def test_the_queue_is_bounded_and_says_so():
    q = serving(limit=2)
    assert [q.submit(g).action for g in "abc"] == ["start", "wait", "wait"]
    d = q.submit("d")
    assert d.action == "reject" and d.reason.startswith("queue_full") and "limit 2" in d.reason
    assert q.refusal().startswith("queue_full")
    q.finish("a")  # one leaves: one more may wait
    assert q.refusal() is None and q.submit("d").action == "wait"


def test_cancel_stops_the_executing_goal_and_drops_a_waiting_one():
    q = serving()
    for g in "abc":
        q.submit(g)
    assert q.cancel("b").action == "removed" and list(q.waiting) == ["c"]
    assert q.cancel("a").action == "cancel_now" and q.executing == "a"  # the server stops it, then finishes it
    assert q.finish("a") == "c"
    assert q.cancel("zzz").action == "unknown" and q.cancel("a").action == "unknown"


def test_stop_serving_aborts_every_goal_executing_first_and_rejects_new_ones_with_the_reason():
    q = serving()
    for g in "abc":
        q.submit(g)
    assert q.stop_serving("layer_inactive:/lca/tracker") == ["a", "b", "c"]
    assert len(q) == 0 and q.finish("a") is None
    d = q.submit("d")
    assert (d.action, d.reason) == ("reject", "layer_inactive:/lca/tracker")
    q.serve()
    assert q.submit("d").action == "start"


def test_a_finished_goal_does_not_start_the_next_while_not_serving():
    q = serving()
    q.submit("a")
    q.submit("b")
    q.why_not = "inactive"  # (stop_serving empties the queue; this is the state it guards)
    assert q.finish("a") is None


def test_a_negative_limit_is_refused():
    with pytest.raises(ValueError, match="limit"):
        GoalQueue(-1)


@pytest.fixture(scope="module")
def unicycle():
    return api.resolve("unicycle").problem


@pytest.mark.parametrize("x0, goal, max_iters, tol, deadline, robot, reason", [
    ([0.0, 0.0], [], 0, 0.0, 0.0, False, "x0 has 2 values, the state is 3-D"),
    ([0.0, math.nan, 0.0], [], 0, 0.0, 0.0, False, "x0 is not finite"),
    ([], [1.0], 0, 0.0, 0.0, False, "goal has 1 values, expected 2"),
    ([], [math.inf, 0.0], 0, 0.0, 0.0, False, "not finite"),
    ([], [1e9, 0.0], 0, 0.0, 0.0, False, "goal [1000000000.0, 0.0]:"),
    ([], [], 0, -1e-3, 0.0, False, "tol must be a finite number >= 0"),
    ([], [], 0, math.nan, 0.0, False, "tol must be a finite number >= 0"),
    ([], [], 0, 0.0, -0.5, False, "deadline must be a positive duration"),
    ([], [], -1, 0.0, 0.0, False, "max_iters must be >= 0"),
    ([0.0, 0.0, 0.0], [], 0, 0.0, 0.0, True, "the start of a robot's goal is its odometry"),
])
def test_each_malformed_goal_has_its_reason(unicycle, x0, goal, max_iters, tol, deadline, robot, reason):
    why = check_goal(unicycle, x0, goal, max_iters, tol, deadline, robot)
    assert why is not None and reason in why, why


def test_a_well_formed_goal_passes(unicycle):
    assert check_goal(unicycle, [0.5, -0.5, 0.1], [4.0, 4.0], 50, 1e-3, 2.0) is None
    assert check_goal(unicycle, [], [], 0, 0.0, 0.0, robot=True) is None
