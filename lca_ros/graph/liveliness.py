"""Liveness from the middleware: DDS liveliness of one writer per node, watched by the others.

Each node of the graph owns a liveliness topic (``alive/<role>``, :func:`.topics.alive_topic`)
and one writer on it, :class:`Alive`: MANUAL_BY_TOPIC with a lease of ``lease_s`` (the graph's
``node_timeout``), asserted by a timer of the node's own executor, so a node that is stopped
(SIGSTOP) or stuck in a callback falls silent and its lease runs out. (AUTOMATIC liveliness is
asserted by a Fast DDS thread, which runs on while Python is stuck.) Nothing is published.

:class:`Watch` reads the liveliness topics of the nodes it watches, with MANUAL_BY_TOPIC readers
of the same lease (Fast DDS tracks a writer's liveliness only for a reader with a finite lease,
and by the reader's kind: an AUTOMATIC reader would be kept alive by the writer participant's
automatic assertions), through rclpy's liveliness-changed events. The events carry counts, not
writer identities: a foreign writer on a node's topic is one more alive writer, and any
not-alive change is taken for the node's loss (a foreign writer that stops raises a false
alarm; one that keeps asserting cannot hide the node's loss). A node is also lost when its
last writer leaves (it exited). It is back once none of its writers is not alive.

Who watches whom: :func:`watched_by`. The launcher watches every node and names a lost one;
each node watches the other three and logs a loss, and the plant without a launcher (``ros2
launch``, ``lca-ros run``) ends its run on the loss of a layer node (:mod:`lca_ros.nodes.plant`).
"""

from __future__ import annotations

import time
from collections.abc import Callable

from rclpy.event_handler import SubscriptionEventCallbacks

from .msgs import message_class
from .qos import to_rclpy
from .topics import LAUNCHER, NODES, alive_topic, node_name

__all__ = ["ASSERT_PERIOD_S", "Alive", "Watch", "assert_period", "watched_by"]

#: The longest time between two assertions of a node's liveliness (shorter for a short lease).
ASSERT_PERIOD_S = 0.25


def assert_period(lease_s: float) -> float:
    """Seconds between a node's assertions: at most :data:`ASSERT_PERIOD_S`, 8 within a lease."""
    return min(ASSERT_PERIOD_S, lease_s / 8.0)


def watched_by(role: str) -> tuple[str, ...]:
    """The roles whose liveliness ``role`` watches: the launcher every node, a node the others."""
    return NODES if role == LAUNCHER else tuple(r for r in NODES if r != role)


class Alive:
    """Node ``role``'s liveliness writer on ``node`` (a :class:`~.node.RosNode`), asserted every
    :func:`assert_period` from the node's executor; its lease is ``lease_s``."""

    def __init__(self, node, role: str, lease_s: float) -> None:
        topic = alive_topic(role)
        self.lease_s = float(lease_s)
        self.pub = node.rclpy_node.create_publisher(message_class(topic.type), topic.name,
                                                    to_rclpy(topic.writer, self.lease_s))
        self.hooks: list[Callable[[], None]] = []  # more work for the same timer (a node's own Watch)
        self.timer = node.create_timer(assert_period(self.lease_s), self._tick)

    def _tick(self) -> None:
        self.pub.assert_liveliness()
        for hook in self.hooks:
            hook()


class Watch:
    """The liveliness of nodes ``roles`` as ``node`` sees it (see the module docstring).

    ``lost``: ``{full node name: time.monotonic() of its loss}`` while lost (``why``: the reason
    of each); ``seen``: the nodes once alive; ``on_change(name, lost, why)`` (optional) is called
    on each loss and return.
    """

    def __init__(self, node, roles, lease_s: float,
                 on_change: Callable[[str, bool, str], None] | None = None) -> None:
        self.lease_s = float(lease_s)
        self.on_change = on_change
        self.lost: dict[str, float] = {}
        self.why: dict[str, str] = {}  # why each node lost counts as lost
        self.seen: set[str] = set()
        self.expected: dict[str, float] = {}  # nodes said to be up, not yet seen alive: since when
        self.names = {role: node_name(role, node.namespace) for role in roles}
        self.subs = []
        for role, name in self.names.items():
            topic = alive_topic(role)
            events = SubscriptionEventCallbacks(liveliness=lambda info, name=name: self._changed(name, info))
            self.subs.append(node.rclpy_node.create_subscription(
                message_class(topic.type), topic.name, lambda msg: None, to_rclpy(topic.reader, self.lease_s),
                event_callbacks=events))

    def expect(self, name: str) -> None:
        """Node ``name`` is up (it said it is ready): if none of its assertions has reached this
        watch within a lease from now, it counts as lost. A writer is alive to a reader only from
        its first assertion after they matched, so a node stopped (or stuck in a callback) before
        that one would otherwise never change its liveliness, and never be named.

        Only for a watch that existed before the node's writer (the launcher's): a reader that
        matches a writer already alive may get no alive event for it (seen with the plant of a
        launcher-less graph, which started after the layer nodes: each was called lost), so there
        an expectation would be a false alarm."""
        if name not in self.seen:
            self.expected.setdefault(name, time.monotonic())

    def _changed(self, name: str, info) -> None:
        """One liveliness-changed event (counts) of node ``name``'s topic."""
        if info.alive_count_change > 0:
            self.seen.add(name)
            self.expected.pop(name, None)
        if info.not_alive_count_change > 0:
            self._lose(name, f"its liveliness lease ({self.lease_s:g} s) ran out: stopped or stuck")
        elif info.alive_count == 0 and info.not_alive_count == 0 and name in self.seen:
            self._lose(name, "its liveliness writer left the graph")
        elif info.not_alive_count == 0 and info.alive_count > 0 and name in self.lost:
            del self.lost[name]
            if self.on_change is not None:
                self.on_change(name, False, "alive again")

    def _lose(self, name: str, why: str) -> None:
        if name in self.lost:
            return
        self.lost[name], self.why[name] = time.monotonic(), why
        if self.on_change is not None:
            self.on_change(name, True, why)

    def check_expected(self) -> None:
        """The expected nodes (:meth:`expect`) whose lease has passed without an assertion: lost."""
        now = time.monotonic()
        for name, since in list(self.expected.items()):
            if now - since > self.lease_s:
                del self.expected[name]
                self._lose(name, f"none of its liveliness assertions arrived within its lease ({self.lease_s:g} s) "
                                 f"after it was ready: stopped or stuck")

    def first_lost(self) -> str | None:
        """The node lost longest ago (None: none is lost now)."""
        self.check_expected()
        return min(self.lost, key=self.lost.get) if self.lost else None
