"""Process-wide DDS context: one Cyclone DDS participant per process, as in ROS 2.

The context creates the domain from :func:`~lca_ros.graph.config.participant_config_xml`
(loopback unless the user explicitly widens discovery), owns the participant and the
``ros_discovery_info`` writer, and republishes ``rmw_dds_common/msg/ParticipantEntitiesInfo``
whenever a node or one of its readers/writers is created or destroyed, so that
``ros2 node list`` on a Jazzy machine sees our nodes.
"""

from __future__ import annotations

import atexit
import os
import threading
from dataclasses import dataclass, field

from cyclonedds.core import Entity, Policy, Qos
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.topic import Topic

from .config import domain_id, participant_config_xml
from .qos import QOS_DISCOVERY_INFO, to_dds_qos
from .schema import get_type, type_hash

__all__ = ["Context", "get_context", "shutdown_context", "gid_of", "delete_entity",
           "DISCOVERY_TOPIC"]

DISCOVERY_TOPIC = "ros_discovery_info"
_PEI = "rmw_dds_common/msg/ParticipantEntitiesInfo"


def delete_entity(entity: Entity | None) -> None:
    """Delete a Cyclone DDS entity (and its children) now instead of at garbage collection.

    The Python binding deletes entities in ``__del__`` (idempotent), it has no public
    ``delete``; calling it explicitly is how entities are destroyed deterministically.
    """
    if entity is not None:
        entity.__del__()


def gid_of(entity: Entity) -> bytes:
    """16-byte DDS GUID (prefix + entity id) of a participant/reader/writer = ROS GID."""
    return entity.guid.bytes


@dataclass
class _NodeEntities:
    namespace: str
    name: str
    readers: list[bytes] = field(default_factory=list)
    writers: list[bytes] = field(default_factory=list)


class Context:
    """One DDS participant on the configured domain, plus the graph bookkeeping.

    Parameters
    ----------
    env : Mapping, optional
        Environment to read ROS_DOMAIN_ID / ROS_AUTOMATIC_DISCOVERY_RANGE /
        ROS_STATIC_PEERS from (default ``os.environ``).
    publish_discovery : bool
        Publish ``ros_discovery_info`` (True for nodes; introspection tools may skip it).
    """

    _domains: dict[int, Domain] = {}
    _domains_lock = threading.Lock()

    def __init__(self, env=None, publish_discovery: bool = True) -> None:
        self.config_xml = participant_config_xml(env)
        self.domain_id = domain_id(env)
        with Context._domains_lock:
            if self.domain_id not in Context._domains:
                # Also expose it to anything else creating participants in-process.
                os.environ["CYCLONEDDS_URI"] = self.config_xml
                Context._domains[self.domain_id] = Domain(self.domain_id, self.config_xml)
        self.participant = DomainParticipant(
            self.domain_id, qos=Qos(Policy.Userdata(b"enclave=/;"))
        )
        self.gid = gid_of(self.participant)
        self._lock = threading.RLock()
        self._topics: dict[str, Topic] = {}
        self._nodes: dict[int, _NodeEntities] = {}
        self._info_writer: DataWriter | None = None
        if publish_discovery:
            pei = get_type(_PEI)
            qos = to_dds_qos(QOS_DISCOVERY_INFO, type_hash(pei))
            topic = self.topic(DISCOVERY_TOPIC, pei)
            self._info_writer = DataWriter(self.participant, topic, qos=qos)
        self.closed = False

    # ------------------------------------------------------------------ topics
    def topic(self, dds_name: str, msg_type: type) -> Topic:
        """The (cached) DDS topic ``dds_name`` of ``msg_type`` on this participant."""
        with self._lock:
            topic = self._topics.get(dds_name)
            if topic is None:
                topic = Topic(self.participant, dds_name, msg_type)
                self._topics[dds_name] = topic
            elif topic.data_type is not msg_type:
                raise TypeError(
                    f"DDS topic {dds_name!r} already used with type "
                    f"{topic.data_type.__name__}, not {msg_type.__name__}"
                )
            return topic

    # ------------------------------------------------------------------ graph
    def add_node(self, key: int, namespace: str, name: str) -> None:
        with self._lock:
            self._nodes[key] = _NodeEntities(namespace, name)
        self.publish_discovery_info()

    def remove_node(self, key: int) -> None:
        with self._lock:
            self._nodes.pop(key, None)
        if not self.closed:
            self.publish_discovery_info()

    def add_endpoint(self, key: int, gid: bytes, is_writer: bool) -> None:
        with self._lock:
            node = self._nodes[key]
            (node.writers if is_writer else node.readers).append(gid)
        self.publish_discovery_info()

    def remove_endpoint(self, key: int, gid: bytes) -> None:
        with self._lock:
            node = self._nodes.get(key)
            if node is not None:
                for seq in (node.readers, node.writers):
                    if gid in seq:
                        seq.remove(gid)
        if not self.closed:
            self.publish_discovery_info()

    def discovery_info(self):
        """The current ``ParticipantEntitiesInfo`` sample of this process."""
        pei = get_type(_PEI)
        gid_t = get_type("rmw_dds_common/msg/Gid")
        nei = get_type("rmw_dds_common/msg/NodeEntitiesInfo")
        with self._lock:
            nodes = [
                nei(
                    node_namespace=n.namespace,
                    node_name=n.name,
                    reader_gid_seq=[gid_t(data=list(g)) for g in n.readers],
                    writer_gid_seq=[gid_t(data=list(g)) for g in n.writers],
                )
                for n in self._nodes.values()
            ]
        return pei(gid=gid_t(data=list(self.gid)), node_entities_info_seq=nodes)

    def publish_discovery_info(self) -> None:
        if self._info_writer is not None and not self.closed:
            self._info_writer.write(self.discovery_info())

    def close(self) -> None:
        """Delete the participant and everything it owns."""
        if self.closed:
            return
        self.closed = True
        self._info_writer = None
        self._topics.clear()
        delete_entity(self.participant)  # deletes every reader/writer/topic under it
        self.participant = None


_default: Context | None = None
_default_lock = threading.Lock()


def get_context() -> Context:
    """The process-wide default context (created on first use)."""
    global _default
    with _default_lock:
        if _default is None or _default.closed:
            _default = Context()
        return _default


def shutdown_context() -> None:
    """Close the process-wide default context, if any (also run at interpreter exit, so
    peers see the participant leave at once instead of after its lease expires)."""
    global _default
    with _default_lock:
        if _default is not None:
            _default.close()
        _default = None


atexit.register(shutdown_context)
