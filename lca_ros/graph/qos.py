"""The graph's QoS profiles, each named once (a small ROS 2 subset), and their rclpy form.

Which topic uses which is the topic table's (:mod:`.topics`). The protocol topics (request,
Reference, Trajectory, Dual) keep every sample of a solve (a burst of iterations must not be
dropped), writers and readers transient local: a reader that has matched a writer may not yet be
matched by it (the two sides learn of each other separately), and a volatile reader misses what
was published in that window for good (across two hosts with 30 % loss the planner once missed
the first SolveRequest so). Writers stay KEEP_LAST, so a slow reader never blocks a publish;
readers are KEEP_ALL, so a flood from a stranger cannot evict the graph's own samples from the
reader's cache (a full reader refuses new samples and a reliable writer repairs them later).
A liveliness topic's writer and readers are MANUAL_BY_TOPIC with a lease given where they are
made (:mod:`.liveliness`).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["QOS_ALIVE", "QOS_ALIVE_READER", "QOS_DEFAULT", "QOS_LATCHED", "QOS_PROTOCOL", "QOS_READER", "QOS_READY",
           "QOS_SENSOR", "QOS_SOLUTION", "QoSProfile", "to_rclpy"]


@dataclass(frozen=True)
class QoSProfile:
    """``depth``: KEEP_LAST depth (0: KEEP_ALL); ``reliable``: RELIABLE, else BEST_EFFORT;
    ``transient_local``: late joiners get the last ``depth`` samples, else VOLATILE;
    ``manual_liveliness``: MANUAL_BY_TOPIC liveliness (with a lease), else the default (AUTOMATIC, none)."""

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False
    manual_liveliness: bool = False


#: rmw_qos_profile_default: reliable, volatile, keep last 10.
QOS_DEFAULT = QoSProfile()
#: "latched" topic: reliable, transient local, keep last 1.
QOS_LATCHED = QoSProfile(depth=1, transient_local=True)
#: rmw_qos_profile_sensor_data: best effort, volatile, keep last 5.
QOS_SENSOR = QoSProfile(depth=5, reliable=False)
#: Writers of the protocol topics: a late reader gets the writer's last 100 samples.
QOS_PROTOCOL = QoSProfile(depth=100, transient_local=True)
#: Readers of the transient-local topics (protocol, solutions, summary, markers): reliable KEEP_ALL.
QOS_READER = QoSProfile(depth=0, transient_local=True)
#: The solution writers keep 64: a fast MPC loop's next solution may come before a reader (the
#: launcher) has taken the last one (with depth 1, solve 1's was once replaced before it was read).
QOS_SOLUTION = QoSProfile(depth=64, transient_local=True)
#: The readiness topic is keyless: the reader keeps every writer's announcement.
QOS_READY = QoSProfile(depth=32, transient_local=True)
#: A node's liveliness: no samples, MANUAL_BY_TOPIC writer and readers (reliable: Fast DDS asserts
#: a reliable writer's liveliness with a heartbeat).
QOS_ALIVE = QoSProfile(depth=1, manual_liveliness=True)
#: Its readers keep every sample (KEEP_ALL): a flood of foreign samples cannot evict a node's own
#: signs of life (:mod:`.liveliness`).
QOS_ALIVE_READER = QoSProfile(depth=0, manual_liveliness=True)


def to_rclpy(profile: QoSProfile, lease_s: float | None = None):
    """The ``rclpy.qos.QoSProfile`` of ``profile`` (``lease_s``: the liveliness lease of a
    ``manual_liveliness`` profile, required there)."""
    from rclpy import qos  # noqa: PLC0415  (rclpy only where a node is made: the table is read without it)
    from rclpy.duration import Duration  # noqa: PLC0415  (as above)

    out = qos.QoSProfile(
        history=qos.HistoryPolicy.KEEP_LAST if profile.depth > 0 else qos.HistoryPolicy.KEEP_ALL,
        depth=max(1, int(profile.depth)),
        reliability=qos.ReliabilityPolicy.RELIABLE if profile.reliable else qos.ReliabilityPolicy.BEST_EFFORT,
        durability=qos.DurabilityPolicy.TRANSIENT_LOCAL if profile.transient_local else qos.DurabilityPolicy.VOLATILE,
    )
    if profile.manual_liveliness:
        if lease_s is None or not lease_s > 0:
            raise ValueError(f"a MANUAL_BY_TOPIC liveliness profile needs a lease > 0, got {lease_s}")
        out.liveliness = qos.LivelinessPolicy.MANUAL_BY_TOPIC
        out.liveliness_lease_duration = Duration(nanoseconds=int(lease_s * 1e9))
    return out
