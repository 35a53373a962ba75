"""The two transports a node of the graph can run on, and what each provides.

* ``rclpy`` (default): ROS 2 Jazzy's rclpy from the PyPI wheels (Fast DDS, or any rmw a ROS
  install provides); real ``rclpy.node.Node`` s with parameter services and ``/rosout``; messages
  are the rosidl-generated ``lca_msgs`` and common_interfaces classes (:mod:`lca_ros.ros2`).
* ``cyclonedds``: the project's own runtime, Cyclone DDS driven directly with ROS 2's wire
  conventions (:mod:`lca_ros.graph`): about 3x faster per hop, and it talks to ROS 2 setups on
  rmw_cyclonedds too; no parameter services, no ``/rosout``.

Both put the same bytes on the wire (XCDR1, ``rt/`` topics, the same type names and hashes), so
nodes of the two transports form one graph. A process uses one transport:
:func:`lca_ros.nodes.common.use_transport` binds the message classes the nodes build.
"""

from __future__ import annotations

from types import SimpleNamespace

TRANSPORTS = ("rclpy", "cyclonedds")
DEFAULT = "rclpy"

#: The message classes the graph uses, by the name the node code knows them by.
_TYPES = {
    "Reference": "lca_msgs/msg/Reference", "Trajectory": "lca_msgs/msg/Trajectory", "Dual": "lca_msgs/msg/Dual",
    "PlantState": "lca_msgs/msg/PlantState", "SolveRequest": "lca_msgs/msg/SolveRequest",
    "String": "std_msgs/msg/String", "Header": "std_msgs/msg/Header", "Time": "builtin_interfaces/msg/Time",
    "PoseStamped": "geometry_msgs/msg/PoseStamped", "Pose": "geometry_msgs/msg/Pose",
    "Point": "geometry_msgs/msg/Point", "Quaternion": "geometry_msgs/msg/Quaternion", "Path": "nav_msgs/msg/Path",
}


def check(name: str) -> str:
    if name not in TRANSPORTS:
        raise ValueError(f"unknown transport {name!r}; expected one of {list(TRANSPORTS)}")
    return name


def message_class(transport: str, type_name: str) -> type:
    """The class of ROS type ``pkg/msg/Name`` on ``transport`` (ValueError if not installed)."""
    if check(transport) == "cyclonedds":
        from .graph.schema import get_type

        return get_type(type_name)
    import importlib

    pkg, sub, name = type_name.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.{sub}"), name)
    except (ImportError, AttributeError):
        raise ValueError(f"message type {type_name!r} is not installed (no Python package {pkg})") from None


def messages(transport: str) -> SimpleNamespace:
    """The graph's message classes on ``transport``, as attributes named as in :data:`_TYPES`."""
    return SimpleNamespace(**{k: message_class(transport, t) for k, t in _TYPES.items()})


def make_node(transport: str, full_name: str, parameter_overrides: dict | None = None):
    """A node named ``full_name`` (e.g. ``/lca/planner``) on ``transport``."""
    if check(transport) == "cyclonedds":
        from .graph import DDSNode, get_context

        return DDSNode(full_name, parameter_overrides=parameter_overrides, context=get_context())
    from .ros2.node import RosNode

    return RosNode(full_name, parameter_overrides=parameter_overrides)


def shutdown(transport: str) -> None:
    """Release the process's middleware (rclpy's context; the Cyclone runtime closes at exit)."""
    if check(transport) == "rclpy":
        from .ros2.node import shutdown as rclpy_shutdown

        rclpy_shutdown()


TYPE_NAMES = dict(_TYPES)
