"""The message classes of the graph: the rosidl-generated ``lca_msgs`` and common_interfaces ones.

``lca_msgs`` is built from ``msgs_schema/lca_msgs`` by ``pip install`` (see
``msgs_schema/build_backend.py``); std/geometry/nav msgs come from the ``ros-jazzy-*`` wheels.
:func:`message_class` imports any installed type by its ROS name (``pkg/msg/Name``).
"""

from __future__ import annotations

import importlib
from types import SimpleNamespace

__all__ = ["TYPE_NAMES", "message_class", "messages"]

#: The message classes the graph uses, by the name the node code knows them by.
TYPE_NAMES = {
    "Reference": "lca_msgs/msg/Reference", "Trajectory": "lca_msgs/msg/Trajectory", "Dual": "lca_msgs/msg/Dual",
    "PlantState": "lca_msgs/msg/PlantState", "SolveRequest": "lca_msgs/msg/SolveRequest",
    "String": "std_msgs/msg/String", "Header": "std_msgs/msg/Header", "Time": "builtin_interfaces/msg/Time",
    "PoseStamped": "geometry_msgs/msg/PoseStamped", "Pose": "geometry_msgs/msg/Pose",
    "Point": "geometry_msgs/msg/Point", "Quaternion": "geometry_msgs/msg/Quaternion", "Path": "nav_msgs/msg/Path",
    "MarkerArray": "visualization_msgs/msg/MarkerArray",
}


def message_class(type_name: str) -> type:
    """The generated class of ROS type ``pkg/msg/Name`` (ValueError if its package is not installed)."""
    try:
        pkg, sub, name = type_name.split("/")
        return getattr(importlib.import_module(f"{pkg}.{sub}"), name)
    except (ValueError, ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r} is not installed (or not a pkg/msg/Name)") from None


def messages() -> SimpleNamespace:
    """The graph's message classes as attributes named as in :data:`TYPE_NAMES`."""
    return SimpleNamespace(**{k: message_class(t) for k, t in TYPE_NAMES.items()})
