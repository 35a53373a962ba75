"""rosbag2 (MCAP) recording and reading of graph topics, through :mod:`rosbags`.

:class:`BagRecorder` subscribes with ``raw=True`` (the CDR bytes rmw hands over, with their 4-byte
encapsulation header: what rosbag2 stores) to a ``topic -> type`` mapping when it starts, before
any publisher exists, and writes each message with its receive time from a thread of its own (a
hidden node ``/_lca_recorder`` with its own executor). Each connection carries the message
definition rosbag2 writes (the ``.msg`` text and its dependencies, from rosbags' Jazzy typestore
with the installed ``lca_msgs`` ``.msg`` files added) and the RIHS01 type hash, so rosbags and
``ros2 bag`` read the bag. :func:`read_bag` decodes with the generated classes.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from .msgs import message_class
from .node import RosNode
from .qos import QoSProfile

__all__ = ["BagRecorder", "read_bag", "bag_topics", "typestore", "type_hash"]


def _share(pkg: str) -> Path:
    """``<prefix>/share/<pkg>`` of an installed interface package."""

    for root in (Path(sys.prefix), *[Path(p) for p in __import__("os").environ.get("AMENT_PREFIX_PATH",
                                                                                   "").split(":") if p]):
        if (root / "share" / pkg).is_dir():
            return root / "share" / pkg
    raise ValueError(f"interface package {pkg!r} is not installed")


@lru_cache(maxsize=1)
def typestore():
    """rosbags' ROS 2 Jazzy typestore with ``lca_msgs`` registered from its installed ``.msg`` files."""

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict = {}
    for f in sorted((_share("lca_msgs") / "msg").glob("*.msg")):
        types.update(get_types_from_msg(f.read_text(), f"lca_msgs/msg/{f.stem}"))
    store.register(types)
    return store


def type_hash(type_name: str) -> str:
    """The RIHS01 hash of ``pkg/msg/Name``, from the type description rosidl installed."""
    pkg, sub, name = type_name.split("/")
    data = json.loads((_share(pkg) / sub / f"{name}.json").read_text())
    return next(h["hash_string"] for h in data["type_hashes"] if h["type_name"] == type_name)


class BagRecorder:
    """Record ``topics`` (``topic -> pkg/msg/Name``) into a new bag directory ``path`` (must not exist):
    :meth:`start`, :meth:`matched`, :meth:`stop` (returns messages written per topic).

    Readers are reliable KEEP_ALL; those of ``transient_local`` topics (whose writers are transient
    local) are transient local too: a writer that matches the recorder only after its first samples
    (discovery is not symmetric: the recorder's reader may see the writer before the writer sees
    it) still hands them over. A volatile reader lost them (seen in CI: a bag with no Trajectory)."""

    def __init__(self, path: str | Path, topics: Mapping[str, str], transient_local: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self.typed = dict(topics)
        self.transient_local = set(transient_local)
        self.counts = {t: 0 for t in self.typed}
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._node = None
        self._subs: dict = {}

    def start(self) -> "BagRecorder":
        store = typestore()
        self._writer.open()
        self._node = RosNode("/_lca_recorder")
        for topic, tname in self.typed.items():
            msgdef, _ = store.generate_msgdef(tname, ros_version=2)
            conn = self._writer.add_connection(topic, tname, msgdef=msgdef, rihs01=type_hash(tname))
            self._subs[topic] = self._node.create_subscription(
                message_class(tname), topic, lambda raw, t=topic, cn=conn: self._write(t, cn, raw),
                QoSProfile(depth=0, transient_local=topic in self.transient_local), raw=True)
        self._thread = threading.Thread(target=self._run, name="bag-recorder", daemon=True)
        self._thread.start()
        return self

    def _write(self, topic: str, conn, raw: bytes) -> None:
        with self._lock:
            if not self._stop.is_set():
                self._writer.write(conn, time.time_ns(), bytes(raw))
                self.counts[topic] += 1

    def _run(self) -> None:
        while not self._stop.is_set():
            self._node.spin_once(0.05)

    def matched(self, topic: str) -> int:
        """Publishers matched by the reader of ``topic`` (0 before any)."""
        sub = self._subs.get(topic)
        return 0 if sub is None else sub.get_publisher_count()

    def stop(self, drain_s: float = 0.2) -> dict[str, int]:
        """Take what is still queued for up to ``drain_s`` s, then close the bag (readable after
        any fault of the graph: the launcher stops the recorder in its ``finally``)."""
        if self._thread is not None:
            time.sleep(drain_s)
            self._stop.set()
            self._thread.join()
            self._thread = None
            self._node.shutdown()
            with self._lock:
                self._writer.close()
        return dict(self.counts)


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> ROS type name of every connection in a bag."""
    with Reader(path) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_bag(path: str | Path, topics: Sequence[str] | None = None, raw: bool = False
             ) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, timestamp_ns, message)`` from a bag in time order, decoded with the
    generated classes (``raw``: the CDR bytes as stored)."""

    with Reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, data in reader.messages(connections=conns):
            yield conn.topic, stamp, bytes(data) if raw else deserialize_message(bytes(data),
                                                                                 message_class(conn.msgtype))
