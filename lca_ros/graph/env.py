"""The environment an rclpy process of lca_ros starts with: loopback only unless asked otherwise.

An unset, ``SYSTEM_DEFAULT`` or ``OFF`` (or any unknown) ``ROS_AUTOMATIC_DISCOVERY_RANGE``
becomes ``LOCALHOST``, so rmw (Fast DDS) discovers and sends on loopback only; ``SUBNET`` or
``ROS_STATIC_PEERS`` widen it only when the user sets them. ``ROS_DOMAIN_ID`` is checked (0..232)
before any participant exists. Fast DDS takes the project's profile (``fastdds.xml``: faster
participant announcements and heartbeats) unless a profiles file is set.
``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` is also set (unless already set), but within one host Fast
DDS still carries the samples over shared memory (measured; see the README's *Network*).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping
from pathlib import Path

__all__ = ["ros_environment", "apply", "domain_id"]


def domain_id(env: Mapping[str, str] | None = None) -> int:
    """The DDS domain id from ``ROS_DOMAIN_ID`` (default 0); ValueError unless an integer in 0..232."""
    env = os.environ if env is None else env
    raw = env.get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    try:
        value = int(raw)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {raw!r}") from None
    if not 0 <= value <= 232:
        raise ValueError(f"ROS_DOMAIN_ID must be in 0..232, got {value}")
    return value


def ros_environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default ``os.environ``) with the discovery range the rule above gives.

    Raises ValueError on a ``ROS_DOMAIN_ID`` that is not an integer in 0..232.
    """
    out = dict(os.environ if env is None else env)
    domain_id(out)  # raises with the reason
    wanted = out.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if wanted == "SUBNET" else "LOCALHOST"
    # asks for UDP only; within one host rmw_fastrtps/Fast DDS 2.14 use shared memory regardless
    out.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")
    # the profile (fastdds.xml): participant announcements every 0.5 s, not 3 s (a late node or a CLI
    # tool waits less to be discovered), and heartbeats every 0.1 s, not 3 s (a sample lost on the
    # network waited for the next one). Fast DDS 2.14 (Jazzy's) reads FASTRTPS_DEFAULT_PROFILES_FILE
    # only, Fast DDS 3 the FASTDDS_ one
    if not (out.get("FASTDDS_DEFAULT_PROFILES_FILE") or out.get("FASTRTPS_DEFAULT_PROFILES_FILE")):
        profile = str(Path(__file__).with_name("fastdds.xml"))
        out["FASTRTPS_DEFAULT_PROFILES_FILE"] = out["FASTDDS_DEFAULT_PROFILES_FILE"] = profile
    return out


def apply(env: MutableMapping[str, str] | None = None) -> None:
    """Put :func:`ros_environment` into ``env`` (default ``os.environ``) before ``rclpy.init``."""
    env = os.environ if env is None else env
    env.update(ros_environment(env))
