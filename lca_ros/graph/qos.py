"""ROS 2 QoS profiles and their translation to Cyclone DDS QoS (as rmw_cyclonedds does)."""

from __future__ import annotations

from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.util import duration

__all__ = ["QoSProfile", "QOS_DEFAULT", "QOS_LATCHED", "QOS_SENSOR", "QOS_DISCOVERY_INFO", "to_dds_qos"]


@dataclass(frozen=True)
class QoSProfile:
    """A ROS 2 QoS profile (subset used by the graph).

    Attributes
    ----------
    depth : int
        History depth (KEEP_LAST); 0 means KEEP_ALL.
    reliable : bool
        RELIABLE if True, BEST_EFFORT otherwise.
    transient_local : bool
        TRANSIENT_LOCAL durability if True (late joiners get the last ``depth``
        samples), VOLATILE otherwise.
    """

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False


#: rmw_qos_profile_default: reliable, volatile, keep last 10.
QOS_DEFAULT = QoSProfile()
#: "latched" topic: reliable, transient local, keep last 1.
QOS_LATCHED = QoSProfile(depth=1, transient_local=True)
#: rmw_qos_profile_sensor_data: best effort, volatile, keep last 5.
QOS_SENSOR = QoSProfile(depth=5, reliable=False)
#: ros_discovery_info: reliable, transient local, keep last 1.
QOS_DISCOVERY_INFO = QoSProfile(depth=1, transient_local=True)


def to_dds_qos(profile: QoSProfile, type_hash: str | None = None) -> Qos:
    """Cyclone DDS QoS for a reader/writer with ``profile``.

    Like rmw_cyclonedds: XCDR1 data representation, infinite max blocking time, and
    ``typehash=RIHS01_...;`` in USER_DATA when ``type_hash`` is given.
    """
    policies = [
        Policy.History.KeepLast(profile.depth) if profile.depth > 0 else Policy.History.KeepAll,
        Policy.Reliability.Reliable(duration(infinite=True)) if profile.reliable
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    if type_hash:
        policies.append(Policy.Userdata(f"typehash={type_hash};".encode()))
    return Qos(*policies)
