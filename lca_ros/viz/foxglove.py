"""The Foxglove bridge: graph topics forwarded to a foxglove-sdk WebSocket server on 127.0.0.1.

:class:`FoxgloveBridge` opens the server (:func:`foxglove.start_server`, bound to ``127.0.0.1``
only), advertises one channel per topic with message encoding ``cdr`` and the ROS 2 message
definition as its schema (schema encoding ``ros2msg``: the ``.msg`` text with its dependencies, as
rosbag2 stores it, from :func:`lca_ros.graph.bag.typestore`), so Foxglove decodes the messages
itself. A hidden rclpy node ``/_lca_foxglove`` subscribes with ``raw=True`` (the CDR bytes with
their encapsulation header, what a ``cdr`` channel carries) and logs each message with its receive
time from a thread of its own: whatever rmw rclpy runs on. Latched topics (transient local writers)
are read transient local, and their last message is sent again when a client subscribes (to every
subscriber of that channel: a repeat of the same latest sample).

The foxglove-sdk server speaks the WebSocket subprotocol ``foxglove.sdk.v1``.
"""

from __future__ import annotations

import errno
import socket
import threading
import time
from collections.abc import Collection, Mapping

import foxglove
import foxglove.layouts as fl

from ..graph.bag import typestore
from ..graph.msgs import message_class
from ..graph.node import RosNode
from ..graph.qos import QoSProfile

HOST = "127.0.0.1"
DEFAULT_PORT = 8765
SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_ENCODING = "cdr"
SCHEMA_ENCODING = "ros2msg"

__all__ = ["FoxgloveBridge", "check_port", "ros2msg_schema", "layout", "HOST", "DEFAULT_PORT", "SUBPROTOCOL"]


def check_port(port) -> int:
    """``port`` as an int when it is an integer in 1..65535 that nothing listens on at 127.0.0.1;
    ValueError saying which it is not."""
    if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
        raise ValueError(f"--foxglove-port must be an integer in 1..65535, got {port!r}")
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the server binds: TIME_WAIT is free
        probe.bind((HOST, port))
    except OSError as e:
        why = "in use" if e.errno == errno.EADDRINUSE else (e.strerror or str(e))
        raise ValueError(f"--foxglove-port {port}: {HOST}:{port} is {why}" if why == "in use"
                         else f"--foxglove-port {port}: cannot bind {HOST}:{port}: {why}") from None
    finally:
        probe.close()
    return port


def ros2msg_schema(type_name: str) -> bytes:
    """The ``ros2msg`` schema of ``pkg/msg/Name``: its ``.msg`` text and every dependency's, each
    after a ``MSG: pkg/Name`` separator (rosbag2's message definition)."""

    text, _ = typestore().generate_msgdef(type_name, ros_version=2)
    return text.encode()


class FoxgloveBridge:
    """Serve ``topics`` (``topic -> pkg/msg/Name``) on ``ws://127.0.0.1:port``; ``latched``: the
    topics whose writers are transient local. :meth:`start`, :meth:`stop` (messages sent per topic)."""

    def __init__(self, port: int, topics: Mapping[str, str], latched: Collection[str] = ()) -> None:
        self.port = int(port)
        self.typed = dict(topics)
        self.latched = set(latched) & set(self.typed)
        self.counts = {t: 0 for t in self.typed}
        self._last: dict[str, bytes] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._server = self._node = self._context = None
        self._channels: dict = {}

    def start(self) -> "FoxgloveBridge":
        """Open the server (RuntimeError if it cannot bind), then subscribe to the topics."""

        bridge = self

        class Listener(foxglove.ServerListener):
            def on_subscribe(self, client, channel) -> None:
                bridge._resend(channel.topic)

        # channels of this bridge only, not the process-wide default; held: a dropped context closes them
        self._context = context = foxglove.Context()
        self._channels = {
            topic: foxglove.Channel(topic, message_encoding=MESSAGE_ENCODING, context=context,
                                    schema=foxglove.Schema(name=tname, encoding=SCHEMA_ENCODING,
                                                           data=ros2msg_schema(tname)))
            for topic, tname in self.typed.items()}
        self._server = foxglove.start_server(name="lca_ros", host=HOST, port=self.port, context=context,
                                             server_listener=Listener())
        self._node = RosNode("/_lca_foxglove")
        for topic, tname in self.typed.items():
            qos = QoSProfile(depth=1, transient_local=True) if topic in self.latched else QoSProfile(depth=100)
            self._node.create_subscription(message_class(tname), topic,
                                           lambda raw, t=topic: self._forward(t, bytes(raw)), qos, raw=True)
        self._thread = threading.Thread(target=self._run, name="foxglove-bridge", daemon=True)
        self._thread.start()
        return self

    def _forward(self, topic: str, raw: bytes) -> None:
        with self._lock:
            if topic in self.latched:
                self._last[topic] = raw
            self._channels[topic].log(raw, log_time=time.time_ns())
            self.counts[topic] += 1

    def _resend(self, topic: str) -> None:
        with self._lock:
            raw = self._last.get(topic)
            if raw is not None:
                self._channels[topic].log(raw, log_time=time.time_ns())

    def _run(self) -> None:
        while not self._stop.is_set():
            self._node.spin_once(0.05)

    def stop(self) -> dict[str, int]:
        """Stop forwarding, close the node and the server; returns messages forwarded per topic."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        if self._node is not None:
            self._node.shutdown()
            self._node = None
        if self._server is not None:
            self._server.stop()
            self._server = None
        for channel in self._channels.values():
            channel.close()
        self._channels, self._context = {}, None
        return dict(self.counts)


def layout(constraints: str, reference_path: str, executed_path: str, dual: str):
    """The Foxglove layout of ``examples/foxglove_layout.json``: a 3-D panel (frame ``map``, top
    view) with the constraint markers and the two paths, beside a plot of the residuals and rho."""

    paths = {reference_path: "#3b82f6", executed_path: "#f97316"}
    topics = {constraints: fl.BaseRendererRosMarkerTopicSettings(visible=True)}
    topics.update({t: fl.BaseRendererPosesTopicSettings(visible=True, type="line", line_width=0.04,
                                                       gradient=(color, color)) for t, color in paths.items()})
    three_d = fl.ThreeDeePanel(title="plan, executed path, constraint sets", config=fl.ThreeDeeConfig(
        follow_tf="map", topics=topics, scene=fl.BaseRendererSceneSettings(),
        camera_state=fl.ThreeDeeCameraState(perspective=False, distance=12.0, phi=0.0, theta_offset=0.0,
                                            target=(1.5, 1.0, 0.0), target_offset=(0.0, 0.0, 0.0),
                                            target_orientation=(0.0, 0.0, 0.0, 1.0), fovy=45.0,
                                            near=0.01, far=5000.0)))
    series = [fl.PlotSeries(value=f"{dual}.{field}", label=label, enabled=True, timestamp_method="receiveTime")
              for field, label in (("primal_residual", "primal residual"), ("dual_residual", "dual residual"),
                                   ("rho", "rho"))]
    plot = fl.PlotPanel(title="ADMM residuals and rho per iteration",
                        config=fl.PlotConfig(paths=series, show_legend=True))
    return fl.Layout(content=fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=3, content=three_d), fl.SplitItem(proportion=2, content=plot)]))
