"""rosbag2 (MCAP) recording from rclpy's serialized messages, through :mod:`rosbags`.

:class:`RosBagRecorder` subscribes with ``raw=True`` (the CDR bytes rmw hands over, with their
4-byte encapsulation header: what rosbag2 stores) to a ``topic -> type`` mapping when it starts,
before any publisher exists, and writes each message with its receive time from a thread of its
own (a hidden node ``/_lca_recorder`` with its own executor). Connections carry the ``.msg``
based message definition and the RIHS01 hash, so rosbags and ``ros2 bag`` read the bag; the
reader is :func:`lca_ros.graph.bag.read_bag`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from pathlib import Path

from rosbags.rosbag2 import StoragePlugin, Writer

__all__ = ["RosBagRecorder"]


class RosBagRecorder:
    """Record ``topics`` (``topic -> pkg/msg/Name``) into a new bag directory ``path``.

    The same interface as the Cyclone transport's :class:`~lca_ros.graph.bag.BagRecorder`:
    :meth:`start`, :meth:`matched`, :meth:`stop` (returns messages written per topic).
    """

    def __init__(self, path: str | Path, topics: Mapping[str, str]) -> None:
        self.path = Path(path)
        self.typed = dict(topics)
        self.counts = {t: 0 for t in self.typed}
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._node = None

    def start(self) -> "RosBagRecorder":
        from ..graph.qos import QoSProfile
        from ..graph.schema import msgdef, type_hash
        from ..transport import message_class
        from .node import RosNode

        self._writer.open()
        self._node = RosNode("/_lca_recorder")
        self._subs = {}
        for topic, tname in self.typed.items():
            conn = self._writer.add_connection(topic, tname, msgdef=msgdef(tname), rihs01=type_hash(tname))
            self._subs[topic] = self._node.create_subscription(message_class("rclpy", tname), topic,
                                           lambda raw, t=topic, cn=conn: self._write(t, cn, raw),
                                           QoSProfile(depth=0), raw=True)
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
        sub = getattr(self, "_subs", {}).get(topic)
        return 0 if sub is None else sub.get_publisher_count()

    def stop(self, drain_s: float = 0.2) -> dict[str, int]:
        """Take what is still queued for up to ``drain_s`` s, then close the bag."""
        if self._thread is not None:
            time.sleep(drain_s)
            self._stop.set()
            self._thread.join()
            self._thread = None
            self._node.shutdown()
            with self._lock:
                self._writer.close()
        return dict(self.counts)
