"""A node's health on ``/diagnostics``, as ``diagnostic_updater`` publishes it (it is not on PyPI).

Once a second each node publishes a ``diagnostic_msgs/DiagnosticArray`` with one
``DiagnosticStatus``: ``name`` and ``hardware_id`` the node's full name, ``level`` OK / WARN /
ERROR, ``message`` one line, ``values`` the node's figures as ``KeyValue`` strings. What goes in it
is the node's (:class:`Health`: a level, a message, the values); this module only publishes it, so
``rqt_robot_monitor`` or Foxglove's diagnostics panel shows the graph's health.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from .msgs import message_class
from .topics import TOPICS

__all__ = ["ERROR", "LEVELS", "OK", "WARN", "Diagnostics", "Health", "worst"]

OK, WARN, ERROR = 0, 1, 2
#: ``DiagnosticStatus.level`` by name (STALE, 3, is the monitor's to say, not a node's).
LEVELS = {"OK": OK, "WARN": WARN, "ERROR": ERROR}
PERIOD_S = 1.0


@dataclass
class Health:
    """One node's status: ``level`` (:data:`OK`, :data:`WARN`, :data:`ERROR`), ``message`` (one
    line), ``values`` (``{key: value}``, published as strings; None is ``n/a``)."""

    level: int = OK
    message: str = "ok"
    values: dict = field(default_factory=dict)

    def raise_to(self, level: int, message: str) -> None:
        """Raise the level to ``level`` (never lower it); the message of the worst level wins,
        messages of the same level are joined."""
        if level > self.level:
            self.level, self.message = level, message
        elif level == self.level and level > OK:
            self.message = f"{self.message}; {message}"


def worst(levels) -> int:
    return max(levels, default=OK)


class Diagnostics:
    """Publish ``health()`` (a :class:`Health`) of ``node`` (a :class:`~.node.RosNode`) on
    ``/diagnostics`` every :data:`PERIOD_S`."""

    def __init__(self, node, health: Callable[[], Health], period_s: float = PERIOD_S) -> None:
        self.node, self.health = node, health
        self.Array = message_class("diagnostic_msgs/msg/DiagnosticArray")
        self.Status = message_class("diagnostic_msgs/msg/DiagnosticStatus")
        self.KeyValue = message_class("diagnostic_msgs/msg/KeyValue")
        self.pub = node.publisher(TOPICS["/diagnostics"])
        self.timer = node.create_timer(period_s, self.publish)

    def status(self):
        """The node's ``DiagnosticStatus`` now."""
        h = self.health()
        name = self.node.full_name
        values = [self.KeyValue(key=str(k), value="n/a" if v is None else str(v)) for k, v in h.values.items()]
        return self.Status(level=bytes([h.level]), name=name, message=h.message, hardware_id=name, values=values)

    def publish(self) -> None:
        msg = self.Array(status=[self.status()])
        msg.header.stamp = self.node.rclpy_node.get_clock().now().to_msg()
        self.pub.publish(msg)
