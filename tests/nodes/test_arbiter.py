"""The layer nodes' request policy (:class:`lca_ros.nodes.arbiter.RequestArbiter`), case by case and
without DDS or a node: what each request gets (start, wait, preempt, reject with its reason), which
solve a stall abandons, and which protocol messages the iteration window takes. The cases include
those the fault trials send on the wire (``lca_ros.faults``: stale, future, duplicated and replayed
ids, forged requests with the plant's next ids, a request flood)."""

from __future__ import annotations

import pytest

from lca_ros.nodes.arbiter import (
    ABANDON_AFTER_S,
    ITERATION_WINDOW,
    OWN_IDS_AHEAD,
    SEEN_IDS,
    Request,
    RequestArbiter,
    Running,
)

G = 4242  # the graph's id
F = 2**40  # foreign ids beyond the graph's (OWN_IDS_AHEAD)


def own(sid, **kw):
    return Request(sid, G, **kw)


def foreign(sid, graph_id=0, **kw):
    return Request(sid, graph_id, **kw)


def run(sid, is_own=True, k=1, progress_at=0.0):
    return Running(sid, is_own, k, progress_at)


def test_an_idle_node_starts_any_request_and_a_busy_one_makes_it_wait():
    a = RequestArbiter(G)
    assert a.decide(own(1), None).action == "start"
    assert a.decide(own(2), run(1)).action == "wait" and a.waiting.solve_id == 2
    assert a.take_waiting().solve_id == 2 and a.waiting is None and a.take_waiting() is None


def test_a_flood_is_coalesced_into_its_latest_request():
    a = RequestArbiter(G)
    a.decide(own(1), None)
    for sid in range(2, 50):
        assert a.decide(own(sid), run(1)).action == "wait"
    assert a.waiting.solve_id == 49


@pytest.mark.parametrize("sid", [1, 0])
def test_a_replayed_or_duplicated_own_id_is_refused(sid):
    a = RequestArbiter(G)
    a.decide(own(sid), None)
    d = a.decide(own(sid), None)  # the same id again, the solve over: a replay
    assert d.action == "reject" and d.reason == "duplicate solve id"


def test_a_replayed_foreign_id_is_refused_and_burns_no_own_id():
    a = RequestArbiter(G)
    assert a.decide(foreign(F + 1), None).action == "start"
    d = a.decide(foreign(F + 1), None)
    assert d.action == "reject" and d.reason == "duplicate solve id (not this graph's request)"
    assert a.decide(own(F + 1), None).action == "start"  # the graph's ids are its own


@pytest.mark.parametrize("sid", [1, 2, 3, OWN_IDS_AHEAD, 2 + OWN_IDS_AHEAD])
def test_foreign_ids_the_graphs_own_may_take_are_refused(sid):
    """The forged-ids trial: foreign requests with the plant's next ids (graph id 0 or another)."""
    a = RequestArbiter(G)
    a.decide(own(2), None)
    for graph_id in (0, 99):
        d = a.decide(foreign(sid, graph_id), None)
        assert d.action == "reject" and "an id the graph's own may take" in d.reason
    assert not a.was_requested(sid) or sid == 2
    assert a.decide(foreign(3 + OWN_IDS_AHEAD), None).action == "start"  # beyond them


@pytest.mark.parametrize("sid", [0, 2**32, 2**64 - 2])
def test_stale_and_far_future_ids_order_nothing(sid):
    """The hostile ``ids`` kind: a stale (0), a future or a far-future id is not compared with the
    solve under way; the graph's own request of any id waits, a foreign one within the graph's ids
    is refused."""
    a = RequestArbiter(G)
    a.decide(own(5), None)
    d = a.decide(foreign(sid), run(5))
    assert d.action == ("reject" if sid <= 5 + OWN_IDS_AHEAD else "wait")
    assert a.decide(own(sid), run(5)).action == "wait" and a.waiting.solve_id == sid
    assert a.decide(foreign(sid + 1), run(5)).action == "reject"  # the graph's ids now follow its latest


def test_the_graphs_own_request_preempts_a_foreign_solve():
    a = RequestArbiter(G)
    assert a.decide(foreign(F), None).action == "start"
    assert a.decide(own(1), run(F, is_own=False)).action == "preempt" and a.waiting.solve_id == 1


def test_a_foreign_request_never_displaces_a_waiting_own_one():
    a = RequestArbiter(G)
    a.decide(own(1), None)
    a.decide(own(2), run(1))
    for sid in (F, F + 1, 2**64 - 2):
        d = a.decide(foreign(sid), run(1))
        assert d.action == "reject" and d.reason == "not this graph's request, and one of its own waits"
    assert a.waiting.solve_id == 2


def test_the_latest_foreign_request_waits_while_no_own_one_does():
    a = RequestArbiter(G)
    a.decide(own(1), None)
    for sid in (F + 10, F + 11, F + 12):
        assert a.decide(foreign(sid, 99), run(1)).action == "wait"
    assert a.waiting.solve_id == F + 12


def test_without_a_graph_id_every_request_is_the_graphs():
    a = RequestArbiter(0)
    a.decide(Request(7, 0), None)
    assert a.decide(Request(1, G), run(7)).action == "wait"  # nothing is foreign: no preemption
    assert a.decide(Request(8, 0), run(7)).action == "wait" and a.waiting.solve_id == 8


def test_a_stalled_solve_is_abandoned_only_for_a_request_that_may_abandon_it():
    a = RequestArbiter(G)
    stalled_own, stalled_foreign = run(1, progress_at=0.0), run(F, is_own=False, progress_at=0.0)
    late, early = ABANDON_AFTER_S + 0.1, ABANDON_AFTER_S - 0.1
    assert not a.abandon(stalled_own, late)  # nothing waits
    a.decide(own(1), None)
    a.decide(foreign(F + 9), stalled_own)
    assert not a.abandon(stalled_own, late)  # an own solve is never abandoned for a foreign request
    assert a.abandon(stalled_foreign, late) and not a.abandon(stalled_foreign, early)
    a.decide(own(2), stalled_own)
    assert a.abandon(stalled_own, late) and not a.abandon(stalled_own, early) and not a.abandon(None, late)


def test_a_cancel_is_the_graphs_own_only_and_ends_or_unqueues_its_solve():
    a = RequestArbiter(G)
    a.decide(own(1), None)
    a.decide(own(2), run(1))
    d = a.decide(foreign(F, cancel=True), run(1))
    assert d.action == "reject" and d.reason == "a cancel that is not this graph's"
    assert a.decide(own(2, cancel=True), run(1)).action == "dropped" and a.waiting is None
    assert a.decide(own(1, cancel=True), run(1)).action == "cancel"
    assert a.decide(own(9, cancel=True), None).action == "ignored"
    assert not a.was_requested(9)  # a cancel is no request


def test_a_node_that_does_not_serve_refuses_every_request_and_forgets_the_waiting_one():
    a = RequestArbiter(G)
    a.decide(own(1), None)
    a.decide(own(2), run(1))
    a.set_serving(False)
    assert a.waiting is None
    d = a.decide(own(3), None)
    assert d.action == "reject" and d.reason.startswith("inactive")
    a.set_serving(True)
    assert a.decide(own(3), None).action == "start"  # refused while inactive: not seen


def test_seen_ids_are_bounded_oldest_first():
    a = RequestArbiter(G)
    for sid in range(1, SEEN_IDS + 2):
        a.decide(own(sid), None)
    assert 1 not in a.seen and 2 in a.seen and len(a.seen) == SEEN_IDS


def test_the_iteration_window():
    a = RequestArbiter(G)
    a.decide(own(5), None)
    r = run(5, k=3)
    assert [a.window(5, k, r) is None for k in range(1, 7)] == [False, True, True, True, True, False]
    assert a.window(5, 6, r) == "iteration outside the window of solve 5 (at iteration 3)"
    assert a.window(4, 0, r) is None  # not requested yet: early, within the first iterations
    assert a.window(4, ITERATION_WINDOW + 1, r) == f"iteration beyond {ITERATION_WINDOW} of a solve not requested"
    a.decide(own(6), r)  # waits: its early messages are taken
    assert a.window(6, 1, r) is None
    a.take_waiting()
    assert a.window(6, 1, r) == "stale (that solve is over or was superseded)"
    assert a.window(5, 3, None) == "stale (that solve is over or was superseded)"  # 5 is over
    assert a.keeps(5, 5) and not a.keeps(6, 5) and not a.keeps(5, None)
