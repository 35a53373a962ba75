"""rosbag2 (MCAP) recording and reading of graph topics, through :mod:`rosbags`.

The recorder subscribes to the requested topics (or to every discovered topic of an
``lca_msgs`` type), and writes each sample's CDR bytes (as Cyclone DDS serializes them,
XCDR1 little endian with the 4-byte encapsulation header, which is what rosbag2 stores)
with the receive time. Connections carry the ``.msg`` based message definition and the
RIHS01 hash, so ``ros2 bag info/play`` on Jazzy can use the file.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication
from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState
from cyclonedds.sub import DataReader
from rosbags.rosbag2 import Reader, StoragePlugin, Writer

from .context import Context
from .naming import dds_to_topic, topic_to_dds
from .node import _matched_count
from .qos import QoSProfile, to_dds_qos
from .schema import get_type, msgdef, ros_type_name, type_hash

__all__ = ["BagRecorder", "record_bag", "read_bag", "bag_topics"]

_ALIVE = SampleState.Any | ViewState.Any | InstanceState.Alive


class BagRecorder:
    """Record topics into a new rosbag2 MCAP bag directory.

    Parameters
    ----------
    path : str or Path
        Bag directory to create (must not exist).
    topics : mapping of str to str, or sequence of str, optional
        ROS topics to record. A mapping ``topic -> ROS type name`` subscribes at :meth:`start`,
        before any publisher exists, so nothing published after that is missed; a sequence of
        names subscribes to each once a publisher of it is discovered (every ``discover_period``
        s, so a publisher's first samples can be missed); None records every discovered topic
        whose type is an ``lca_msgs`` type.
    context : Context, optional
        DDS context (default: a fresh one that does not announce a node).

    Use as a context manager or call :meth:`start` / :meth:`stop`; or :func:`record_bag`.
    """

    def __init__(self, path: str | Path, topics: Mapping[str, str] | Sequence[str] | None = None,
                 context: Context | None = None, discover_period: float = 0.2) -> None:
        self.path = Path(path)
        self.typed = dict(topics) if isinstance(topics, Mapping) else {}
        self.topics = list(topics) if topics is not None else None
        self.discover_period = discover_period
        self.ctx = context or Context(publish_discovery=False)
        self.counts: dict[str, int] = {}
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        self._readers: dict[str, tuple[DataReader, Any]] = {}
        self._pubs = BuiltinDataReader(self.ctx.participant, BuiltinTopicDcpsPublication)
        self._pubs_cond = ReadCondition(self._pubs, _ALIVE)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # ---------------------------------------------------------------- internals
    def _discover(self) -> None:
        for ep in self._pubs.read(N=10_000, condition=self._pubs_cond):
            if not ep.sample_info.valid_data:
                continue
            topic = dds_to_topic(ep.topic_name)
            if topic is None or topic in self._readers:
                continue
            try:
                tname = ros_type_name(ep.type_name)
            except ValueError:
                continue
            wanted = (topic in self.topics) if self.topics is not None \
                else tname.startswith("lca_msgs/")
            if wanted:
                self._add(topic, tname)

    def _add(self, topic: str, tname: str) -> None:
        msg_type = get_type(tname)
        reader = DataReader(self.ctx.participant, self.ctx.topic(topic_to_dds(topic), msg_type),
                            qos=to_dds_qos(QoSProfile(depth=0), type_hash(msg_type)))
        conn = self._writer.add_connection(topic, tname, msgdef=msgdef(tname),
                                           rihs01=type_hash(tname))
        self._readers[topic] = (reader, conn)
        self.counts[topic] = 0

    def matched(self, topic: str) -> int:
        """Publishers matched by the reader of ``topic`` (0 if it has none yet)."""
        entry = self._readers.get(topic)
        return 0 if entry is None else _matched_count(entry[0].get_matched_publications)

    def poll(self) -> int:
        """Discover new topics and write pending samples; returns samples written."""
        self._discover()
        return self._write_pending()

    def _write_pending(self) -> int:
        written = 0
        for topic, (reader, conn) in self._readers.items():
            for msg in reader.take(N=1024):
                if not msg.sample_info.valid_data:
                    continue
                self._writer.write(conn, time.time_ns(), msg.serialize(use_version_2=False))
                self.counts[topic] += 1
                written += 1
        return written

    def _run(self) -> None:
        last = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now - last >= self.discover_period:
                self._discover()
                last = now
            if not self._write_pending():
                time.sleep(0.002)

    # ---------------------------------------------------------------- control
    def start(self) -> "BagRecorder":
        """Open the bag and record in a background thread."""
        self._writer.open()
        for topic, tname in self.typed.items():
            self._add(topic, tname)
        self._thread = threading.Thread(target=self._run, name="bag-recorder", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> dict[str, int]:
        """Stop recording, close the bag; returns messages written per topic."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
            self.poll()
            self._writer.close()
        return dict(self.counts)

    def __enter__(self) -> "BagRecorder":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def record_bag(path: str | Path, topics: Sequence[str] | None = None,
               duration: float | None = None, context: Context | None = None) -> dict[str, int]:
    """Record ``topics`` (None: all lca topics) for ``duration`` s (None: until Ctrl-C).

    Returns the number of messages written per topic.
    """
    rec = BagRecorder(path, topics, context).start()
    try:
        deadline = None if duration is None else time.monotonic() + duration
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.05)
    except KeyboardInterrupt:
        pass
    return rec.stop()


def bag_topics(path: str | Path) -> dict[str, str]:
    """Topic -> ROS type name of every connection in a bag."""
    with Reader(path) as reader:
        return {c.topic: c.msgtype for c in reader.connections}


def read_bag(path: str | Path, topics: Sequence[str] | None = None
             ) -> Iterator[tuple[str, int, Any]]:
    """Yield ``(topic, timestamp_ns, message)`` from a bag, in time order.

    Messages are decoded with the graph's own types (lca_msgs and common_interfaces).
    """
    with Reader(path) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, stamp, raw in reader.messages(connections=conns):
            yield conn.topic, stamp, get_type(conn.msgtype).deserialize(bytes(raw))
