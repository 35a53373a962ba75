"""ROS 2 <-> DDS name mangling (rmw_cyclonedds conventions) and node-name helpers."""

from __future__ import annotations

import re

from .schema import dds_type_name, ros_type_name

__all__ = [
    "topic_to_dds", "dds_to_topic", "dds_type_name", "ros_type_name",
    "split_node_name", "logger_name",
]

_NAME_RE = re.compile(r"^(/[A-Za-z_][A-Za-z0-9_]*)+$")


def topic_to_dds(topic: str, namespace: str = "/") -> str:
    """ROS topic ``/foo/bar`` -> DDS topic ``rt/foo/bar``.

    A relative name (no leading ``/``) is resolved against ``namespace``.
    """
    if not topic.startswith("/"):
        topic = namespace.rstrip("/") + "/" + topic
    if not _NAME_RE.match(topic):
        raise ValueError(f"invalid ROS topic name {topic!r}")
    return "rt" + topic


def dds_to_topic(dds_topic: str) -> str | None:
    """DDS topic ``rt/foo`` -> ROS topic ``/foo``; None for non-topic DDS names."""
    if dds_topic.startswith("rt/"):
        return dds_topic[2:]
    return None


def split_node_name(full_name: str) -> tuple[str, str]:
    """``/lca/planner`` -> (``/lca``, ``planner``); ``planner`` -> (``/``, ``planner``)."""
    if not full_name.startswith("/"):
        full_name = "/" + full_name
    if not _NAME_RE.match(full_name):
        raise ValueError(f"invalid ROS node name {full_name!r}")
    namespace, _, name = full_name.rpartition("/")
    return (namespace or "/"), name


def logger_name(full_name: str) -> str:
    """ROS logger name of a node: ``/lca/planner`` -> ``lca.planner``."""
    return full_name.strip("/").replace("/", ".")
