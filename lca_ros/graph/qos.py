"""The graph's QoS profiles (a small ROS 2 subset) and their rclpy form."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["QoSProfile", "QOS_DEFAULT", "QOS_LATCHED", "QOS_SENSOR", "to_rclpy"]


@dataclass(frozen=True)
class QoSProfile:
    """``depth``: KEEP_LAST depth (0: KEEP_ALL); ``reliable``: RELIABLE, else BEST_EFFORT;
    ``transient_local``: late joiners get the last ``depth`` samples, else VOLATILE."""

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False


#: rmw_qos_profile_default: reliable, volatile, keep last 10.
QOS_DEFAULT = QoSProfile()
#: "latched" topic: reliable, transient local, keep last 1.
QOS_LATCHED = QoSProfile(depth=1, transient_local=True)
#: rmw_qos_profile_sensor_data: best effort, volatile, keep last 5.
QOS_SENSOR = QoSProfile(depth=5, reliable=False)


def to_rclpy(profile: QoSProfile):
    """The ``rclpy.qos.QoSProfile`` of ``profile``."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile as RclQoS, ReliabilityPolicy

    return RclQoS(
        history=HistoryPolicy.KEEP_LAST if profile.depth > 0 else HistoryPolicy.KEEP_ALL,
        depth=max(1, int(profile.depth)),
        reliability=ReliabilityPolicy.RELIABLE if profile.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.transient_local else DurabilityPolicy.VOLATILE,
    )
