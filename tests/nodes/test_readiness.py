"""Each node's readiness follows from the topic table and counts the graph's own readers by role
(issue 30, item 3): without DDS, on a stand-in of rclpy's graph queries, a ``topic echo``, the
recorder or the Foxglove bridge reading a topic counts for nothing."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from lca_ros.graph.topics import STARTER, TOPICS, alive_topic, awaited
from lca_ros.nodes.process import ready_checks


def test_what_each_node_waits_for_is_the_tables():
    """The literals the nodes had (``>= 2`` readers of what a layer writes, ``>= 3`` of the plant's
    requests, a writer of each topic read), now derived from ``writers`` / ``readers``."""
    def table(role):
        return {(t.name, side): set(roles) for t, side, roles in awaited(role)}

    assert table("planner") == {("reference", "readers"): {"tracker", "dual"}, ("solve_request", "writers"): {"plant"},
                                ("trajectory", "writers"): {"tracker"}, ("dual", "writers"): {"dual"}}
    assert table("tracker") == {("trajectory", "readers"): {"planner", "dual"}, ("solve_request", "writers"): {"plant"},
                                ("reference", "writers"): {"planner"}, ("dual", "writers"): {"dual"}}
    assert table("dual") == {("dual", "readers"): {"planner", "tracker"}, ("solve_request", "writers"): {"plant"},
                             ("reference", "writers"): {"planner"}, ("trajectory", "writers"): {"tracker"}}
    assert table(STARTER) == {("solve_request", "readers"): {"planner", "tracker", "dual"},
                              ("solution/reference", "writers"): {"dual"}, ("solution/trajectory", "writers"): {"dual"},
                              ("dual", "writers"): {"dual"}}  # (serving: the plant reads every Dual)


@dataclass
class _Info:
    node_name: str
    node_namespace: str
    endpoint_gid: tuple = (1, 2)


class _Graph:
    """rclpy's graph queries over a list of ``(topic, "pub" | "sub", node name)``."""

    def __init__(self, endpoints):
        self.endpoints = endpoints

    def resolve_topic_name(self, name):
        return name if name.startswith("/") else "/lca/" + name

    def _infos(self, topic, kind):
        return [_Info(n.rpartition("/")[2], n.rpartition("/")[0] or "/", (i,))
                for i, (t, k, n) in enumerate(self.endpoints) if t == topic and k == kind]

    def get_subscriptions_info_by_topic(self, topic):
        return self._infos(topic, "sub")

    def get_publishers_info_by_topic(self, topic):
        return self._infos(topic, "pub")


class _Entity:
    def __init__(self, graph, topic, kind):
        self.graph, self.topic, self.kind = graph, "/lca/" + topic, kind

    def get_subscription_count(self):  # matched readers: everyone's
        return len(self.graph.get_subscriptions_info_by_topic(self.topic))

    def get_publisher_count(self):
        return len(self.graph.get_publishers_info_by_topic(self.topic))


class _Node:
    namespace = "/lca"

    def __init__(self, graph):
        self.rclpy_node = graph


def _alive(role, name=None):
    return (alive_topic(role).full(), "pub", name or f"/lca/{role}")


def _checks(graph):
    node = _Node(graph)
    ents = {"reference": _Entity(graph, "reference", "pub"), "dual": _Entity(graph, "dual", "sub"),
            "trajectory": _Entity(graph, "trajectory", "sub"), "solve_request": _Entity(graph, "solve_request", "sub")}
    return ready_checks(node, "planner", ents)


def _ready(graph):
    return all(c() for c in _checks(graph))


def test_the_graphs_readers_count_and_an_echo_a_recorder_or_a_bridge_does_not():
    ring = [("/lca/dual", "pub", "/lca/dual"), ("/lca/trajectory", "pub", "/lca/tracker"),
            ("/lca/solve_request", "pub", "/lca/plant"), _alive("tracker"), _alive("dual")]
    tools = [("/lca/reference", "sub", "/_lca_cli_123"), ("/lca/reference", "sub", "/lca/launcher"),
             ("/lca/reference", "sub", "/foxglove_bridge")]
    assert not _ready(_Graph(ring + tools))  # three readers matched, none of them the tracker or the dual
    assert not _ready(_Graph(ring + tools + [("/lca/reference", "sub", "/lca/tracker")]))  # the dual's is missing
    assert _ready(_Graph(ring + [("/lca/reference", "sub", "/lca/tracker"), ("/lca/reference", "sub", "/lca/dual")]))


def test_a_node_is_known_by_its_liveliness_writer_whatever_its_name():
    """``-r __node:=`` renames a node; it is still the graph's tracker if it writes alive/tracker."""
    ring = [("/lca/dual", "pub", "/lca/dual"), ("/lca/trajectory", "pub", "/lca/t2"),
            ("/lca/solve_request", "pub", "/lca/plant"), _alive("tracker", "/lca/t2"), _alive("dual")]
    readers = [("/lca/reference", "sub", "/lca/t2"), ("/lca/reference", "sub", "/lca/dual")]
    assert _ready(_Graph(ring + readers))
    unknown = [e for e in ring if e[0] != TOPICS["alive/tracker"].full()]
    assert not _ready(_Graph(unknown + readers))  # no alive/tracker writer: /lca/t2 is nobody's tracker


def test_the_plants_requests_wait_for_the_three_layers_by_role_and_a_mode_without_a_topic_says_none():
    """The plant's former literal (``>= 3`` readers of its requests) from the table: a reader of each
    layer's role; its ``dual`` reader (serving only) is ``None`` one-shot, and a key left out
    altogether is a programming error."""
    layers = [_alive(r) for r in ("planner", "tracker", "dual")]
    solution = [("/lca/solution/reference", "pub", "/lca/dual"), ("/lca/solution/trajectory", "pub", "/lca/dual")]

    def ready(graph, dual="none"):
        ents = {"solve_request": _Entity(graph, "solve_request", "pub"),
                "solution/reference": _Entity(graph, "solution/reference", "sub"),
                "solution/trajectory": _Entity(graph, "solution/trajectory", "sub"),
                "dual": None if dual == "none" else _Entity(graph, "dual", "sub")}
        return all(c() for c in ready_checks(_Node(graph), STARTER, ents))

    readers = [("/lca/solve_request", "sub", f"/lca/{r}") for r in ("planner", "tracker", "dual")]
    tools = [("/lca/solve_request", "sub", n) for n in ("/_lca_cli_1", "/foxglove_bridge", "/lca/launcher")]
    assert ready(_Graph(layers + solution + readers))
    assert not ready(_Graph(layers + solution + readers[:2] + tools))  # three matched, the dual's missing
    assert not ready(_Graph(layers + solution + readers), dual="serving")  # serving: the dual's Dual awaited
    assert ready(_Graph(layers + solution + readers + [("/lca/dual", "pub", "/lca/dual")]), dual="serving")
    with pytest.raises(KeyError):
        ready_checks(_Node(_Graph([])), STARTER, {"solve_request": None})
