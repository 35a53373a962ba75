"""Graph runtime of lca_ros: ROS 2 node graph over Cyclone DDS, rmw_cyclonedds wire-compatible.

No rclpy needed: nodes talk DDS directly, following ROS 2 Jazzy's rmw_cyclonedds
conventions (``rt/`` topics, ``pkg::msg::dds_::Name_`` types, XCDR1, RIHS01
``typehash`` in USER_DATA, ``ros_discovery_info``), so a Jazzy machine can
``ros2 topic list/echo`` and ``ros2 node list`` the graph. Participants stay on
loopback unless ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` / ``ROS_STATIC_PEERS`` is set.

Modules: :mod:`.schema` (.msg parsing, hashes, DDS types), :mod:`.msgs` (message
classes), :mod:`.arrays` (numpy <-> fields, dimension checks), :mod:`.config`
(participant XML), :mod:`.qos`, :mod:`.naming`, :mod:`.context` (participant,
discovery info), :mod:`.node` (Node interface, DDSNode), :mod:`.introspect`
(topic list/echo/hz, node list), :mod:`.bag` (MCAP recorder/reader).
This package never imports :mod:`lca_ros.core`.
"""

from .arrays import check_dims, from_field, to_field
from .bag import BagRecorder, bag_topics, read_bag, record_bag
from .config import participant_config_xml
from .context import Context, get_context, shutdown_context
from .introspect import node_list, topic_echo, topic_hz, topic_list, topic_types
from .msgs import (
    Dual, Header, PlantState, Reference, SolveRequest, String, Time, Trajectory,
    get_msg_type, make_header, stamp_now,
)
from .node import DDSNode, Logger, Node, Publisher, Subscription, Timer, parse_ros_args, spin_nodes
from .qos import QOS_DEFAULT, QOS_LATCHED, QOS_SENSOR, QoSProfile
from .schema import dds_type_name, msgdef, register_msg, ros_type_name, type_hash

__all__ = [
    "check_dims", "from_field", "to_field",
    "BagRecorder", "bag_topics", "read_bag", "record_bag",
    "participant_config_xml", "Context", "get_context", "shutdown_context",
    "node_list", "topic_echo", "topic_hz", "topic_list", "topic_types",
    "Dual", "Header", "PlantState", "Reference", "SolveRequest", "String", "Time", "Trajectory",
    "get_msg_type", "make_header", "stamp_now",
    "DDSNode", "Logger", "Node", "Publisher", "Subscription", "Timer", "parse_ros_args",
    "spin_nodes", "QOS_DEFAULT", "QOS_LATCHED", "QOS_SENSOR", "QoSProfile",
    "dds_type_name", "msgdef", "register_msg", "ros_type_name", "type_hash",
]
