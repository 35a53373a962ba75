"""The graph on rclpy: the installed lca_msgs, the loopback environment, ROS parameters at run time.

The parameter test runs the three solver nodes as real ``lca-ros run`` processes on rclpy and
plays the plant itself (an rclpy node in the test), so it sees every Dual of two cold solves and
can compare each with the in-process layered solve under the options the parameters set.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lca_ros import api
from lca_ros.graph.qos import QOS_PROTOCOL, QOS_READY
from lca_ros.graph.topics import TOPICS, node_name

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in TOPICS.items()}

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def test_lca_msgs_is_built_into_the_venv():
    """``pip install`` built the interfaces with rosidl into this environment: the Python package
    beside rclpy, the libraries in the venv's lib/, linked to find each other from there."""
    import lca_msgs
    import lca_msgs.msg

    prefix = Path(sys.prefix).resolve()
    assert Path(lca_msgs.__file__).resolve().is_relative_to(prefix)
    libs = sorted((prefix / "lib").glob("liblca_msgs__rosidl_*.so"))
    names = {p.name for p in libs}
    for kind in ("generator_c", "typesupport_c", "typesupport_fastrtps_c", "typesupport_introspection_c",
                 "generator_py"):
        assert f"liblca_msgs__rosidl_{kind}.so" in names
    assert (prefix / "share/ament_index/resource_index/packages/lca_msgs").exists()
    assert (prefix / "share/lca_msgs/msg/Dual.msg").exists()
    if shutil.which("readelf"):
        ext = next(Path(lca_msgs.__file__).parent.glob("lca_msgs_s__rosidl_typesupport_c*.so"))
        dyn = subprocess.run(["readelf", "-d", str(ext)], capture_output=True, text=True).stdout
        assert "$ORIGIN/../../.." in dyn, dyn  # site-packages/lca_msgs -> lib/
    assert lca_msgs.msg.Dual(rho=2.0).rho == 2.0


@pytest.mark.parametrize("given, expected", [(None, "LOCALHOST"), ("SYSTEM_DEFAULT", "LOCALHOST"),
                                             ("OFF", "LOCALHOST"), ("localhost", "LOCALHOST"),
                                             ("SUBNET", "SUBNET")])
def test_discovery_range_is_loopback_unless_asked(given, expected):
    from lca_ros.graph.env import ros_environment

    env = {} if given is None else {"ROS_AUTOMATIC_DISCOVERY_RANGE": given}
    assert ros_environment(env)["ROS_AUTOMATIC_DISCOVERY_RANGE"] == expected


def test_fast_dds_runs_on_udp_with_faster_announcements_unless_set():
    from lca_ros.graph.env import ros_environment

    env = ros_environment({})
    assert env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"
    profile = Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"])  # what Jazzy's Fast DDS 2.14 reads
    assert env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(profile)  # Fast DDS 3's
    assert profile.is_file() and "leaseAnnouncement" in profile.read_text() and "heartbeatPeriod" in profile.read_text()
    for var in ("FASTDDS_DEFAULT_PROFILES_FILE", "FASTRTPS_DEFAULT_PROFILES_FILE"):  # the user's file wins
        mine = ros_environment({"FASTDDS_BUILTIN_TRANSPORTS": "SHM", var: "/x.xml"})
        assert mine["FASTDDS_BUILTIN_TRANSPORTS"] == "SHM" and mine[var] == "/x.xml"
        assert all(mine.get(v) in (None, "/x.xml") for v in ("FASTDDS_DEFAULT_PROFILES_FILE",
                                                             "FASTRTPS_DEFAULT_PROFILES_FILE"))


@pytest.mark.parametrize("domain", ["999", "abc", "-1"])
def test_bad_domain_id_is_refused(domain):
    from lca_ros.graph.env import ros_environment

    with pytest.raises(ValueError, match="ROS_DOMAIN_ID"):
        ros_environment({"ROS_DOMAIN_ID": domain})


def test_every_node_process_starts_on_loopback(monkeypatch, tmp_path):
    """Whatever range the shell had (here SYSTEM_DEFAULT), each node process's environment says
    LOCALHOST."""
    from lca_ros.api.launcher import launch

    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT")
    seen = {}

    def on_started(pids):
        for name, pid in pids.items():
            raw = Path(f"/proc/{pid}/environ").read_bytes().split(b"\0")
            seen[name] = dict(kv.decode().split("=", 1) for kv in raw if b"=" in kv)

    out = launch("linear2d", verbose=False, on_started=on_started, log_dir=tmp_path)
    assert out["converged"]
    assert set(seen) == {"/lca/planner", "/lca/tracker", "/lca/dual", "/lca/plant"}
    assert {env["ROS_AUTOMATIC_DISCOVERY_RANGE"] for env in seen.values()} == {"LOCALHOST"}


class _Plant:
    """The test's stand-in for /lca/plant: sends cold SolveRequests and keeps every Dual."""

    def __init__(self, spec) -> None:
        from lca_ros.graph.node import RosNode
        from lca_ros.nodes import protocol as c

        self.c, self.spec = c, spec
        self.node = RosNode("/lca/test_plant")
        self.duals: dict[int, list] = {}
        self.ready: set[str] = set()
        self.pub = self.node.create_publisher(c.SolveRequest, T["solve_request"], QOS_PROTOCOL)
        self.node.create_subscription(c.Dual, T["dual"], self._on_dual, QOS_PROTOCOL)
        self.node.create_subscription(c.String, T["ready"], lambda m: self.ready.add(m.data.split(" ")[-1]),
                                      QOS_READY)  # "ROLE NAME"

    def _on_dual(self, m) -> None:
        self.duals.setdefault(int(m.solve_id), []).append(m)

    def spin_until(self, cond, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not cond():
            if time.monotonic() > deadline:
                pytest.fail(f"timed out waiting for {what}")
            self.node.spin_once(0.05)

    def solve(self, solve_id: int, timeout: float = 60.0) -> list:
        p = self.spec.problem
        self.pub.publish(self.c.request_msg(solve_id, p.x0, p.m))
        self.spin_until(lambda: any(d.converged or d.finished for d in self.duals.get(solve_id, [])), timeout,
                        f"the end of solve {solve_id}")
        return sorted(self.duals[solve_id], key=lambda d: d.iteration)


def _in_process(**options):
    spec = api.resolve("unicycle", 0, 0, {**options, "fused": False})
    return api.solve(spec)


def test_parameters_are_read_and_set_through_the_parameter_services(processes, node_env):
    """``--ros-args -p`` wins over ``--set`` at start; a set rho / tol / tracker_iters applies from
    the next solve (each solve equals the in-process one under those options); a bad value is
    refused with the reason and changes nothing; the plant's configuration is read-only."""
    from lca_ros.graph import params

    base = [sys.executable, "-m", "lca_ros", "run"]
    for name in ("planner", "tracker"):
        processes.start([*base, name, "unicycle", "--set", "rho=5"], env=node_env)
    processes.start([*base, "dual", "unicycle", "--set", "rho=5", "--ros-args", "-p", "rho:=10"], env=node_env)
    plant = _Plant(api.resolve("unicycle", 0, 0))
    try:
        solvers = {node_name(k) for k in ("planner", "tracker", "dual")}
        plant.spin_until(lambda: solvers <= plant.ready, 180, "the solver nodes' readiness")
        assert params.param_get("/lca/dual", "rho") == 10.0  # --ros-args over --set
        assert params.param_get("/lca/tracker", "tracker_iters") == 2
        described = params.param_list("/lca/dual")
        assert described["tol"]["description"] and described["rho"]["range"][0] > 0

        first = plant.solve(1)
        ref = _in_process(rho=10.0)
        assert first[0].rho == 10.0 and first[-1].iteration == ref.iterations

        params.param_set("/lca/dual", "rho", 3)  # an int for a double, as a user types it
        params.param_set("/lca/dual", "tol", 1e-4)
        params.param_set("/lca/tracker", "tracker_iters", 3)
        second = plant.solve(2)
        ref = _in_process(rho=3.0, tol=1e-4, tracker_iters=3)
        assert second[0].rho == 3.0 and second[-1].iteration == ref.iterations
        assert second[-1].oracle_calls == ref.oracle_calls and second[-1].converged

        with pytest.raises(params.ParamError, match="out of range"):
            params.param_set("/lca/dual", "rho", -1.0)
        with pytest.raises(params.ParamError, match="tracker_iters"):
            params.param_set("/lca/tracker", "tracker_iters", 0)
        with pytest.raises(params.ParamError, match="no parameter"):
            params.param_get("/lca/dual", "no_such_parameter")
        assert params.param_get("/lca/dual", "rho") == 3.0  # nothing changed

        cli = subprocess.run([*base[:-1], "param", "set", "/lca/dual", "tol", "-5"], env=node_env,
                             capture_output=True, text=True, timeout=60)
        assert cli.returncode == 2 and "refused" in cli.stderr and len(cli.stderr.strip().splitlines()) == 1
    finally:
        plant.node.shutdown()


def test_plant_parameters_are_read_only_and_logs_reach_rosout(cli, run_cli, wait_stderr):
    """The plant's configuration is read-only; a node's log lines reach /rosout, where `topic echo`
    reads them. The test causes the line it waits for: once the echo's reader is on /rosout, a goal
    far outside any workspace, which the plant logs as ignored."""
    from lca_ros.graph.node import RosNode
    from lca_ros.nodes import protocol as c

    graph = cli("launch", "unicycle", "--mpc", "--mpc-mode", "receding", "--set", "mpc_steps=3000")
    wait_stderr(graph, r"graph ready")
    out = run_cli("param", "set", "/lca/plant", "mpc_every", "3")
    assert out.returncode == 2 and "read-only" in out.stderr, out.stderr
    probe = RosNode("/lca_test/rosout_probe")
    try:
        goals = probe.create_publisher(c.PoseStamped, T["goal"])
        echo = cli("topic", "echo", "/rosout", "--once", "--timeout", "120")
        deadline = time.monotonic() + 120
        while probe.rclpy_node.count_subscribers("/rosout") < 1 and echo.poll() is None \
                and time.monotonic() < deadline:  # the echo's reader is discovered (or it has read a line
            probe.spin_once(0.05)  # already: /rosout is transient local, and the CLI starts in under a second)
        far = c.PoseStamped(header=c.make_header(), pose=c.Pose(position=c.Point(x=1e6, y=0.0, z=0.0),
                                                                 orientation=c.Quaternion(w=1.0)))
        while echo.poll() is None and time.monotonic() < deadline:
            goals.publish(far)  # logged as ignored (the first at once, then at most every 10 s)
            probe.spin_once(0.5)
        log, err = echo.communicate(timeout=30)
    finally:
        probe.shutdown()
    assert echo.returncode == 0 and "name: lca." in log, log + err
    info = run_cli("node", "info", "/lca/dual", "--wait", "3")
    assert info.returncode == 0 and "/lca/dual/set_parameters" in info.stdout, info.stdout + info.stderr


@pytest.mark.parametrize("args, reason", [(("dual", "unicycle", "--ros-args", "-p", "rho:=-3"), "out of range"),
                                          (("dual", "unicycle", "--ros-args", "-p", "rho:=abc"), "expected float"),
                                          (("plant", "unicycle", "--mpc", "--set", "mpc_every=0"), "mpc_every")])
def test_a_parameter_outside_its_descriptor_exits_2(run_cli, args, reason):
    """A value its descriptor refuses (range, type) stops `run` with exit 2 and one line naming it."""
    out = run_cli("run", *args, timeout=120)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 2 and len(lines) == 1 and reason in lines[0] and "Traceback" not in out.stderr
