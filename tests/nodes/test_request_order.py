"""The solver nodes' request handling (:class:`lca_ros.nodes.solver.SolverNode`), without DDS: the
graph's own requests (``SolveRequest.graph_id``) come before foreign ones, whatever their order.

A foreign participant's requests are well formed and cannot be told from the graph's by sender
(rclpy gives no publisher id); before ``graph_id``, a foreign request that reached a node before
the plant's first one, or a stall under load while a foreign request waited, made the node drop
the graph's own solve (seen once in CI: ``input-ids``, the planner never answered).
"""

from __future__ import annotations

import time

import pytest

from lca_ros import api
from lca_ros.api.spec import new_graph_id
from lca_ros.nodes import protocol as c
from lca_ros.nodes.params import node_settings
from lca_ros.nodes.solver import ABANDON_AFTER_S, OWN_IDS_AHEAD, ProblemCache, SolverNode

GRAPH = 4242
F = 2**40  # foreign ids beyond the graph's (OWN_IDS_AHEAD)


class _Logger:
    def __init__(self):
        self.lines = []

    def info(self, text):
        self.lines.append(text)

    warn = error = info


class _Node:
    """What SolverNode asks of its RosNode: parameters, a logger, timers (never fired here)."""

    namespace = "/lca"

    def __init__(self, params):
        self.params, self.logger = dict(params), _Logger()

    def override(self, name, default):
        return self.params.get(name, default)

    def declare_parameter(self, name, default, *_):
        return self.params.get(name, default)

    def get_logger(self):
        return self.logger

    def create_timer(self, *_):
        return None


class _Layer(SolverNode):
    role = "planner"

    def advance(self):  # no layer math: only which solve runs
        pass


@pytest.fixture(scope="module")
def spec():
    return api.resolve("unicycle", 0, 0)


def _layer(spec, graph_id=GRAPH):
    node = _Node({"graph_id": graph_id})
    return _Layer(spec, ProblemCache(spec, "unicycle", 0, 0, {}, node.logger), node)


def _req(spec, sid, graph_id):
    return c.request_msg(sid, spec.problem.x0, spec.problem.m, graph_id=graph_id)


def test_a_foreign_solve_is_preempted_by_the_graphs_own_request(spec):
    n = _layer(spec)
    n.on_request(_req(spec, F + 7, 0))  # a foreign request reaches the idle node first
    assert n.current == F + 7 and not n.solve.own
    n.on_request(_req(spec, 1, GRAPH))
    assert n.current == 1 and n.solve.own and n.running() and n.waiting is None
    assert any(f"preempted solve {F + 7}" in line for line in n.node.logger.lines)


def test_foreign_requests_never_displace_a_waiting_own_one(spec):
    n = _layer(spec)
    n.on_request(_req(spec, 1, GRAPH))
    n.on_request(_req(spec, 2, GRAPH))  # waits (the plant never does this; a second client of the graph might)
    for sid in (2**64 - 2, F, 2**32):
        n.on_request(_req(spec, sid, 0))
    assert n.current == 1 and int(n.waiting.solve_id) == 2
    n.end(n.solve)
    assert n.current == 2 and n.solve.own


def test_the_latest_foreign_request_waits_while_no_own_one_does(spec):
    n = _layer(spec)
    n.on_request(_req(spec, 1, GRAPH))
    for sid in (F + 10, F + 11, F + 12):
        n.on_request(_req(spec, sid, 99))
    assert int(n.waiting.solve_id) == F + 12
    n.end(n.solve)
    assert n.current == F + 12 and not n.solve.own


def test_a_stalled_own_solve_is_not_abandoned_for_a_foreign_request(spec):
    n = _layer(spec)
    n.on_request(_req(spec, 1, GRAPH))
    n.on_request(_req(spec, F + 9, 0))
    n.solve.progress_at = time.monotonic() - 2 * ABANDON_AFTER_S
    n.abandon_stalled()
    assert n.current == 1 and n.running()
    n.on_request(_req(spec, 2, GRAPH))  # an own request does abandon it
    n.abandon_stalled()
    assert n.current == 2 and n.running()


def test_a_stalled_foreign_solve_is_abandoned_for_another_foreign_request(spec):
    n = _layer(spec)
    n.on_request(_req(spec, F + 9, 0))
    n.on_request(_req(spec, F + 10, 0))
    n.abandon_stalled()
    assert n.current == F + 9  # not stalled yet
    n.solve.progress_at = time.monotonic() - 2 * ABANDON_AFTER_S
    n.abandon_stalled()
    assert n.current == F + 10


def test_without_a_graph_id_every_request_is_the_graphs(spec):
    n = _layer(spec, graph_id=0)
    n.on_request(_req(spec, 7, 0))
    n.on_request(_req(spec, 1, GRAPH))  # waits: nothing is foreign, the solve under way is not preempted
    n.on_request(_req(spec, 8, 0))  # the latest wins
    assert n.current == 7 and int(n.waiting.solve_id) == 8


@pytest.mark.parametrize("forged_graph_id", [0, 99])
def test_foreign_requests_with_the_graphs_next_ids_burn_none_of_them(spec, forged_graph_id):
    """Issue 20, item 1: forged requests carrying the plant's next three solve ids (graph_id 0 or
    a foreign one) are refused before the duplicate rule, so the plant's own requests of those
    ids are served, each at once."""
    n = _layer(spec)
    n.on_request(_req(spec, 1, GRAPH))
    n.end(n.solve)
    for sid in (2, 3, 4):
        n.on_request(_req(spec, sid, forged_graph_id))
    assert n.current == 1 and not n.running() and n.waiting is None
    assert sum("with an id the graph's own may take" in line for line in n.node.logger.lines) == 1  # rate limited
    for sid in (2, 3, 4):
        n.on_request(_req(spec, sid, GRAPH))
        assert n.current == sid and n.solve.own and n.running()
        n.end(n.solve)
    assert not any("duplicate solve id" in line for line in n.node.logger.lines)


def test_the_graphs_id_space_follows_its_latest_request(spec):
    n = _layer(spec)
    n.on_request(_req(spec, OWN_IDS_AHEAD, 0))  # within the graph's ids before its first request
    assert n.solve is None
    n.on_request(_req(spec, OWN_IDS_AHEAD + 1, 0))  # beyond them: served (the graph has none)
    assert n.current == OWN_IDS_AHEAD + 1 and not n.solve.own
    n.on_request(_req(spec, 5, GRAPH))  # preempts it
    n.on_request(_req(spec, 5 + OWN_IDS_AHEAD, 0))  # now within the graph's: refused, not waiting
    assert n.current == 5 and n.waiting is None
    n.on_request(_req(spec, OWN_IDS_AHEAD + 1, 0))  # within them now (and seen before)
    assert n.waiting is None


def test_a_duplicate_of_the_graphs_own_request_is_still_refused(spec):
    n = _layer(spec)
    n.on_request(_req(spec, 1, GRAPH))
    n.end(n.solve)
    n.on_request(_req(spec, 1, GRAPH))
    assert not n.running() and any("duplicate solve id" in line for line in n.node.logger.lines)


def test_graph_id_is_checked_before_a_node_starts():
    assert node_settings({"graph_id": 12})[1].graph_id == 12
    with pytest.raises(ValueError, match=r"graph_id must be an integer in \[0, 9223372036854775807\]"):
        node_settings({"graph_id": -1})
    assert 1 <= new_graph_id() < 2**63
