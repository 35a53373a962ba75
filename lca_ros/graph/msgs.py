"""Message classes used on the lca graph (Cyclone DDS types derived from the schemas).

``Reference``, ``Trajectory``, ``Dual``, ``PlantState`` and ``SolveRequest`` come from
the ``lca_msgs`` ``.msg`` files; the standard types from ros2_pyterfaces' copies of
ROS 2 ``common_interfaces``. Any other known type: :func:`get_msg_type`.
"""

from __future__ import annotations

import time as _time

from .schema import get_type as get_msg_type

__all__ = [
    "get_msg_type", "stamp_now", "make_header",
    "Reference", "Trajectory", "Dual", "PlantState", "SolveRequest",
    "Header", "Time", "String", "PoseStamped", "Path", "ParticipantEntitiesInfo",
    "LCA_TYPES",
]

Reference = get_msg_type("lca_msgs/msg/Reference")
Trajectory = get_msg_type("lca_msgs/msg/Trajectory")
Dual = get_msg_type("lca_msgs/msg/Dual")
PlantState = get_msg_type("lca_msgs/msg/PlantState")
SolveRequest = get_msg_type("lca_msgs/msg/SolveRequest")

Header = get_msg_type("std_msgs/msg/Header")
Time = get_msg_type("builtin_interfaces/msg/Time")
String = get_msg_type("std_msgs/msg/String")
PoseStamped = get_msg_type("geometry_msgs/msg/PoseStamped")
Path = get_msg_type("nav_msgs/msg/Path")
ParticipantEntitiesInfo = get_msg_type("rmw_dds_common/msg/ParticipantEntitiesInfo")

#: lca_msgs type names, as ``pkg/msg/Name``.
LCA_TYPES = tuple(t.__ros_typename__ for t in (Reference, Trajectory, Dual, PlantState, SolveRequest))


def stamp_now():
    """``builtin_interfaces/Time`` of the current wall-clock time."""
    ns = _time.time_ns()
    return Time(sec=ns // 10**9, nanosec=ns % 10**9)


def make_header(frame_id: str = ""):
    """``std_msgs/Header`` stamped now."""
    return Header(stamp=stamp_now(), frame_id=frame_id)
