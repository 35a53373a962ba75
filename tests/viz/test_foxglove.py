"""``lca-ros launch --foxglove``: a WebSocket client speaks the Foxglove protocol to a real launch.

One launch of ``unicycle-corridor`` with ``--foxglove`` and ``--record``: the client (``websockets``,
subprotocol ``foxglove.sdk.v1``) sees the channels advertised with their ROS 2 schemas, subscribes
to all, and what it receives decodes (``rclpy.serialization.deserialize_message``) to the messages
the bag recorded in the same run; the markers are the scenario's constraint sets around the final
plan the launcher printed. Also: the latched re-send, the 127.0.0.1-only binding, the bad ports,
the bag plot of that bag and the layout file.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)

from lca_ros import api  # noqa: E402
from lca_ros.graph.bag import read_bag  # noqa: E402
from lca_ros.graph.topics import bridged, recorded  # noqa: E402

FOXGLOVE_TOPICS = set(bridged())
RECORD_TOPICS = {name: t.type for name, t in recorded().items()}
from lca_ros.graph.topics import TOPICS  # noqa: E402
from lca_ros.viz import foxglove as fx  # noqa: E402
from lca_ros.viz.markers import constraint_markers  # noqa: E402

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in TOPICS.items()}

REPO = Path(__file__).resolve().parents[2]
SCENARIO = "unicycle-corridor"
pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child_env() -> dict:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    return env


class Client(threading.Thread):
    """A Foxglove WebSocket client: connects (retrying until ``deadline`` s), subscribes to every
    advertised channel and keeps ``(topic, payload)`` of each binary message until the server goes."""

    def __init__(self, url: str, deadline: float = 120.0) -> None:
        super().__init__(daemon=True)
        self.url, self.deadline = url, deadline
        self.subprotocol = None
        self.server_info: dict = {}
        self.channels: dict[int, dict] = {}
        self.messages: list[tuple[str, bytes]] = []
        self.subscribed = threading.Event()
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as e:  # noqa: BLE001 - reported by the test
            self.error = e

    async def _main(self) -> None:
        import websockets

        end = time.monotonic() + self.deadline
        while True:
            try:
                ws = await websockets.connect(self.url, subprotocols=[fx.SUBPROTOCOL], max_size=None)
                break
            except OSError:
                if time.monotonic() > end:
                    raise
                await asyncio.sleep(0.05)
        self.subprotocol = ws.subprotocol
        by_sub: dict[int, str] = {}
        try:
            async for frame in ws:
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg["op"] == "serverInfo":
                        self.server_info = msg
                    elif msg["op"] == "advertise":
                        subs = []
                        for ch in msg["channels"]:
                            self.channels[ch["id"]] = ch
                            by_sub[ch["id"] + 1000] = ch["topic"]
                            subs.append({"id": ch["id"] + 1000, "channelId": ch["id"]})
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                        self.subscribed.set()
                elif frame[0] == 0x01:  # messageData: op, subscription id (u32), log time (u64), payload
                    (sub,) = struct.unpack_from("<I", frame, 1)
                    self.messages.append((by_sub[sub], bytes(frame[13:])))
        except websockets.ConnectionClosed:
            pass

    def decoded_as(self, topic: str, cls) -> list:
        from rclpy.serialization import deserialize_message

        return [deserialize_message(raw, cls) for t, raw in self.messages if t == topic]

    def decoded(self, topic: str) -> list:
        from lca_ros.graph.msgs import message_class

        return self.decoded_as(topic, message_class(RECORD_TOPICS[topic]))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """One launch with --foxglove and --record, watched by a Client from before the nodes start."""
    port = free_port()
    bag = tmp_path_factory.mktemp("fox") / "bag"
    client = Client(f"ws://127.0.0.1:{port}")
    client.start()
    proc = subprocess.Popen([sys.executable, "-m", "lca_ros", "launch", SCENARIO, "--foxglove", "--foxglove-port",
                             str(port), "--record", str(bag), "--json", "--quiet"], cwd=REPO, env=child_env(),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=240)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, 9)
            proc.wait()
    client.join(timeout=30)
    assert proc.returncode == 0, err
    assert client.error is None, repr(client.error)
    return json.loads(out), bag, client


def test_channels_are_advertised_with_ros2_schemas(run):
    out, _, client = run
    assert client.subprotocol == fx.SUBPROTOCOL
    by_topic = {ch["topic"]: ch for ch in client.channels.values()}
    assert set(by_topic) == set(FOXGLOVE_TOPICS)  # not the per-iteration topics without --foxglove-all
    assert T["reference"] not in by_topic and T["trajectory"] not in by_topic
    for topic, ch in by_topic.items():
        assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg"
        assert ch["schemaName"] == RECORD_TOPICS[topic]
    # the schema is the .msg text rosidl installed, its dependencies after "MSG:" separators
    from lca_ros.graph.bag import _share

    dual = by_topic[T["dual"]]["schema"]
    text = (_share("lca_msgs") / "msg" / "Dual.msg").read_text()
    declared = [line.split("#")[0].split() for line in text.splitlines()]
    first_block = dual.split("\n=====")[0].splitlines()
    assert [line.split()[:2] for line in first_block if line.strip()] == [d[:2] for d in declared if d]
    assert "MSG: std_msgs/Header" in dual
    assert "MSG: visualization_msgs/Marker" in by_topic[T["viz/constraints"]]["schema"]
    assert out["graph"]["foxglove"]["url"] == client.url


def test_dual_and_path_decode_to_what_the_graph_published(run):
    out, bag, client = run
    recorded = {t: [m for tt, _, m in read_bag(bag, [t])] for t in (T["dual"], T["viz/reference_path"],
                                                                    T["viz/executed_path"])}
    duals = client.decoded(T["dual"])
    assert len(duals) == out["admm_iterations"] + 1  # Dual(1, 0..K): subscribed before the first
    assert duals == recorded[T["dual"]]  # field by field, arrays included
    final = duals[-1]
    assert final.converged and final.iteration == out["admm_iterations"]
    assert final.primal_residual == out["primal_residual"] and final.rho == out["rho"]
    for topic in (T["viz/reference_path"], T["viz/executed_path"]):
        paths = client.decoded(topic)
        assert paths and paths == recorded[topic]
    plan = np.array([(p.pose.position.x, p.pose.position.y) for p in client.decoded(T["viz/reference_path"])[-1].poses])
    np.testing.assert_allclose(plan, np.asarray(out["r"])[:, :2], rtol=0, atol=1e-12)


def _without_stamps(ma):
    for m in ma.markers:
        m.header.stamp.sec = m.header.stamp.nanosec = 0
    return ma


def test_markers_are_the_constraint_sets_around_the_final_plan(run):
    out, bag, client = run
    received = client.decoded(T["viz/constraints"])
    recorded = [m for _, _, m in read_bag(bag, [T["viz/constraints"]])]
    assert received and recorded and received[-1] == recorded[-1]
    problem = api.resolve(SCENARIO).problem
    from rclpy.serialization import deserialize_message, serialize_message

    expected = constraint_markers(problem, plan=np.asarray(out["r"]))
    expected = deserialize_message(serialize_message(expected), type(expected))  # colours are float32 on the wire
    assert _without_stamps(received[-1]) == _without_stamps(expected)
    names = {m.text for m in received[-1].markers if m.text}
    assert all(any(con.name in n for n in names) for con in problem.state_constraints)


def test_latched_topic_is_sent_to_a_late_subscriber_on_127_0_0_1_only():
    """A bridge in-process: a latched String published before any client exists reaches one that
    subscribes later; nothing listens on the machine's other addresses."""
    from std_msgs.msg import String

    from lca_ros.graph.node import RosNode
    from lca_ros.graph.qos import QOS_LATCHED

    port = free_port()
    topic = f"/lca_test/latched_{os.getpid()}"
    bridge = fx.FoxgloveBridge(port, {topic: "std_msgs/msg/String"}, latched={topic}).start()
    pub_node = RosNode(f"/lca_test/pub_{os.getpid()}")
    try:
        pub = pub_node.create_publisher(String, topic, QOS_LATCHED)
        pub.publish(String(data="latest"))
        deadline = time.monotonic() + 20
        while bridge.counts[topic] < 1 and time.monotonic() < deadline:
            pub_node.spin_once(0.05)
        assert bridge.counts[topic] == 1
        client = Client(f"ws://127.0.0.1:{port}", deadline=10)
        client.start()
        assert client.subscribed.wait(10)
        deadline = time.monotonic() + 10
        while not client.messages and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [m.data for m in client.decoded_as(topic, String)] == ["latest"]
        for addr in other_addresses():
            with socket.socket() as s:
                s.settimeout(2)
                assert s.connect_ex((addr, port)) != 0, f"the bridge answers on {addr}"
    finally:
        pub_node.shutdown()
        bridge.stop()


def other_addresses() -> list[str]:
    """The machine's IPv4 addresses other than loopback (from ``ip -4 -o addr``; none without it)."""
    try:
        text = subprocess.run(["ip", "-4", "-o", "addr"], capture_output=True, text=True, timeout=5).stdout
    except (OSError, subprocess.TimeoutExpired):
        return []
    addrs = [line.split()[3].split("/")[0] for line in text.splitlines() if len(line.split()) > 3]
    return [a for a in addrs if not a.startswith("127.")]


@pytest.mark.parametrize("port", ["0", "65536", "-1", "http"])
def test_port_out_of_range_exits_2_before_any_node(port, tmp_path):
    res = subprocess.run([sys.executable, "-m", "lca_ros", "launch", "unicycle", "--foxglove", "--foxglove-port", port,
                          "--log-dir", str(tmp_path / "logs")], cwd=REPO, env=child_env(), capture_output=True,
                         text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and "--foxglove-port" in res.stderr
    assert not list((tmp_path / "logs").glob("*.log"))


def test_port_in_use_exits_2_before_any_node(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        t0 = time.monotonic()
        res = subprocess.run([sys.executable, "-m", "lca_ros", "launch", "unicycle", "--foxglove", "--foxglove-port",
                              str(port), "--log-dir", str(tmp_path / "logs")], cwd=REPO, env=child_env(),
                             capture_output=True, text=True, timeout=120)
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == f"lca-ros: error: --foxglove-port {port}: 127.0.0.1:{port} is in use"
    assert not list((tmp_path / "logs").glob("*.log"))  # no node was started
    assert time.monotonic() - t0 < 60


def test_foxglove_options_need_foxglove(tmp_path):
    res = subprocess.run([sys.executable, "-m", "lca_ros", "launch", "unicycle", "--foxglove-port", "9000"], cwd=REPO,
                         env=child_env(), capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    assert res.stderr.strip() == "lca-ros: error: --foxglove-port and --foxglove-all need --foxglove"


def test_bag_plot_draws_the_bag(run, tmp_path):
    """The PNG shows the recorded markers where they are: a point of the first corridor strip, away
    from both paths and the other strip, has the strip's colour over white."""
    from matplotlib.image import imread

    from lca_ros.viz import bagplot

    out, bag, _ = run
    png = tmp_path / "plot.png"
    info = bagplot.plot_bag(bag, png)
    scene = bagplot.read_scene(bag)
    assert info["plan_points"] == info["executed_points"] == api.resolve(SCENARIO).problem.N + 1
    assert info["markers_drawn"] == len(scene["markers"]) - 1  # all but the DELETEALL
    fig, ax, _ = bagplot.render(scene, title=bag.name)
    fig.savefig(png, format="png")
    img = imread(png)
    problem = api.resolve(SCENARIO).problem
    strip = next(m for m in scene["markers"] if m.ns == "constraint/0" and m.type == 1)
    paths = np.concatenate([scene["plan"][:, :2], scene["executed"][:, :2]])
    lo_y = strip.pose.position.y - strip.scale.y / 2
    other = problem.state_constraints[1]  # y in [1.5, 2.5]: stay below it, and off the grid lines
    off_grid = lambda v: abs(v - round(v)) > 0.08  # noqa: E731
    candidates = [(x, y) for x in np.linspace(0.15, 0.85, 8) for y in np.linspace(lo_y + 0.15, 1.35, 13)
                  if off_grid(x) and off_grid(y) and not np.all(other.G[:, :2] @ (x, y) <= other.h)]
    point = max(candidates, key=lambda q: np.min(np.linalg.norm(paths - q, axis=1)))
    assert np.min(np.linalg.norm(paths - point, axis=1)) > 0.2
    px, py = ax.transData.transform(point)
    pixel = img[int(round(img.shape[0] - py)), int(round(px))][:3]
    a = strip.color.a
    expected = (1 - a) * np.ones(3) + a * np.array([strip.color.r, strip.color.g, strip.color.b])
    np.testing.assert_allclose(pixel, expected, atol=0.03)


def test_bag_plot_bad_input_exits_2(tmp_path):
    for argv in (["bag", "plot", str(tmp_path / "missing")], ["bag", "plot", str(tmp_path)]):
        res = subprocess.run([sys.executable, "-m", "lca_ros", *argv], cwd=REPO, env=child_env(),
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert res.stderr.startswith("lca-ros: error: ")


def test_layout_file_is_the_generated_layout_of_served_topics():
    from lca_ros.graph.msgs import message_class

    path = REPO / "examples" / "foxglove_layout.json"
    committed = json.loads(path.read_text())
    assert committed == json.loads(fx.layout(T["viz/constraints"], T["viz/reference_path"], T["viz/executed_path"],
                                             T["dual"]).to_json())
    three_d, plot = (item["content"] for item in committed["content"]["items"])
    assert set(three_d["config"]["topics"]) <= set(FOXGLOVE_TOPICS)
    fields = message_class(RECORD_TOPICS[T["dual"]]).get_fields_and_field_types()
    for series in plot["config"]["paths"]:
        topic, _, field = series["value"].rpartition(".")
        assert topic in FOXGLOVE_TOPICS and field in fields


def test_foxglove_all_adds_the_per_iteration_topics():
    from lca_ros.api.launcher import foxglove_bridge

    default, everything = foxglove_bridge(free_port()), foxglove_bridge(free_port(), everything=True)
    assert set(everything.typed) - set(default.typed) == {T["reference"], T["trajectory"], T["solve_request"]}
    assert everything.typed[T["reference"]] == "lca_msgs/msg/Reference"
    # latched: exactly the topics whose writers are transient local with depth 1 (solutions, markers, summary)
    assert default.latched == {T["solution/reference"], T["solution/trajectory"], T["viz/constraints"],
                               T["plant/summary"]}
