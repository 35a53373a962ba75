"""The environment an rclpy process of lca_ros starts with: loopback only unless asked otherwise.

The same rule as the Cyclone transport (:mod:`lca_ros.graph.config`): an unset,
``SYSTEM_DEFAULT`` or ``OFF`` (or any unknown) ``ROS_AUTOMATIC_DISCOVERY_RANGE`` becomes
``LOCALHOST``, so rmw (Fast DDS) discovers and sends on loopback only; ``SUBNET`` or
``ROS_STATIC_PEERS`` widen it only when the user sets them. ``ROS_DOMAIN_ID`` is checked
(0..232) before any participant exists.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, MutableMapping

__all__ = ["ros_environment", "apply"]


def ros_environment(env: Mapping[str, str] | None = None) -> dict[str, str]:
    """``env`` (default ``os.environ``) with the discovery range the rule above gives.

    Raises ValueError on a ``ROS_DOMAIN_ID`` that is not an integer in 0..232.
    """
    from ..graph.config import domain_id

    out = dict(os.environ if env is None else env)
    domain_id(out)  # raises with the reason
    wanted = out.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper()
    out["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if wanted == "SUBNET" else "LOCALHOST"
    return out


def apply(env: MutableMapping[str, str] | None = None) -> None:
    """Put :func:`ros_environment` into ``env`` (default ``os.environ``) before ``rclpy.init``."""
    env = os.environ if env is None else env
    env.update(ros_environment(env))
