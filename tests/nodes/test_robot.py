"""Driving a robot the graph does not simulate (``plant_interface=robot``) through the stand-in
robot node (``lca-ros run robot unicycle``): real node processes over DDS, Twist and Odometry only.

Lockstep, the closed loop through the robot is the built-in plant's; in real time it reaches the
goal and its commands stay within the limits; stale odometry (the robot's injected sensor fault),
SIGINT and SIGTERM stop the robot with a zero Twist (the robot says when a zero command stops it).
"""

from __future__ import annotations

import json
import os
import re
import signal
import time

import numpy as np
import pytest
import yaml

from lca_ros import api
from lca_ros.api.launcher import launch
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import TOPICS
from lca_ros.nodes.protocol import PoseStamped
from lca_ros.scenarios.data import scenario_files

pytestmark = [pytest.mark.graph, pytest.mark.timeout(600)]

STOPPED = r"stopped by a zero command at \[[^\]]*\] \(command (\d+)\)"


def _robot(cli, wait_stderr, target="unicycle", *sets):
    proc = cli("run", "robot", target, *[a for s in sets for a in ("--set", s)])
    wait_stderr(proc, r"robot at \[")
    return proc


def _exit_log(proc) -> str:
    """What the robot logs until it exits on SIGINT."""
    proc.send_signal(signal.SIGINT)
    return proc.communicate(timeout=60)[1]


def _done(log: str) -> tuple[int, list[float], list[float]]:
    """The robot's exit line: its commands, its largest (|v|, |omega|) and where it is."""
    m = re.search(r"robot done: (\d+) commands, \d+ steps, max \|v\| (\S+), max \|omega\| (\S+), at \[([^\]]*)\]", log)
    assert m, log
    return int(m[1]), [float(m[2].rstrip(",")), float(m[3].rstrip(","))], [float(v) for v in m[4].split(",")]


def test_lockstep_the_closed_loop_through_the_robot_is_the_built_in_plants(cli, wait_stderr):
    robot = _robot(cli, wait_stderr, "unicycle", "robot_lockstep=true")
    cl = launch("unicycle", overrides={"plant_interface": "robot", "odom_lockstep": True}, verbose=False)["closed_loop"]
    spec = api.resolve("unicycle", 0, 0, overrides={"fused": False})
    sim = api.closed_loop(spec, api.solve(spec))  # the built-in plant (as the graph runs it: test_closed_loops.py)
    assert cl["stop_reason"] == sim["stop_reason"] == "finished" and cl["success"] and sim["success"]
    assert cl["steps"] == sim["steps"] == 20
    for k in ("terminal_error", "rms_tracking_error", "max_violation"):
        assert cl[k] == pytest.approx(sim[k], rel=0, abs=1e-9), k
    assert cl["robot"]["commands"] == 21 and cl["robot"]["zero_commands"] == 1  # 20 steps, then the stop
    assert cl["robot"]["frame"] == "map"
    log = _exit_log(robot)
    commands, _, where = _done(log)
    assert commands >= 21  # (and a zero Twist again when the launcher stopped the plant)
    assert int(re.search(STOPPED, log)[1]) == 21  # the goal's final time reached: a zero Twist
    np.testing.assert_allclose(where, sim["x_final"], rtol=0, atol=1e-9)  # the robot stands where the plant ends


def test_real_time_it_reaches_the_goal_and_never_commands_past_the_limits(cli, wait_stderr, tmp_path):
    data = yaml.safe_load(scenario_files()["unicycle"].read_text())
    data.update(name="unicycle-limited", constraints={"input": {"lower": [-4.0, -1.5], "upper": [4.0, 1.5]}})
    target = tmp_path / "unicycle_limited.yaml"
    target.write_text(yaml.safe_dump(data))
    robot = _robot(cli, wait_stderr, str(target))
    cl = launch(str(target), overrides={"plant_interface": "robot"}, verbose=False)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl
    v, w = cl["robot"]["max_abs_command"]
    assert v <= 4.0 and w <= 1.5
    assert v > 0.95 * 4.0  # the limit is active (the unconstrained plan goes past 9 m/s)
    _, (rv, rw), _ = _done(_exit_log(robot))
    assert rv <= 4.0 and rw <= 1.5 and rv == pytest.approx(v, rel=1e-5)  # what the robot got (the log's 6 digits)


def _long_launch(cli, *sets):
    """A 10 s real-time run (horizon 100) on the robot, through the launcher's process (``sets``: ``--set``
    values, or other arguments that start with ``--``, each with its value)."""
    args = ["launch", "unicycle", "--json", "--set", "plant_interface=robot", "--set", "horizon=100"]
    it = iter(sets)
    for s in it:
        args += [s, next(it)] if s.startswith("--") else ["--set", s]
    return cli(*args)


def test_stale_odometry_stops_the_robot_and_aborts_the_run_with_the_reason(cli, wait_stderr):
    robot = _robot(cli, wait_stderr, "unicycle", "robot_cmd_timeout=0", "robot_odom_fault=1.0")
    out, _ = _long_launch(cli, "odom_timeout=0.5").communicate(timeout=300)
    cl = json.loads(out)["closed_loop"]
    assert cl["stop_reason"] == "odom_stale" and not cl["success"], cl
    assert "s old (odom_timeout 0.5 s)" in cl["stop_detail"]
    assert 5 <= cl["steps"] < 100  # it ran, then stopped ~1.5 s in, not at the end
    log = _exit_log(robot)
    assert "odometry fault" in log
    assert int(re.search(STOPPED, log)[1]) < 100  # a zero Twist: the robot stands


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_the_plant_exiting_stops_the_robot(cli, wait_stderr, sig):
    robot = _robot(cli, wait_stderr, "unicycle", "robot_cmd_timeout=0")
    graph = _long_launch(cli)
    pid = int(wait_stderr(graph, r"started /lca/plant \(pid (\d+)\)")[1])
    wait_stderr(robot, r"first command")
    os.kill(pid, sig)
    assert int(wait_stderr(robot, STOPPED, timeout=60)[1]) < 100  # a zero Twist long before the run's end


def _wait_log(path, pattern: str, timeout: float = 120.0) -> re.Match:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = re.search(pattern, path.read_text()) if path.exists() else None
        if m:
            return m
        time.sleep(0.2)
    raise AssertionError(f"no {pattern!r} in {path}:\n{path.read_text() if path.exists() else '(none)'}")


def test_a_goal_from_rviz_in_the_odometrys_frame_replans_one_in_another_frame_is_refused(cli, wait_stderr, tmp_path):
    robot = _robot(cli, wait_stderr, "unicycle", "robot_cmd_timeout=0")
    graph = _long_launch(cli, "--log-dir", str(tmp_path))
    plant_log = tmp_path / "plant.log"
    wait_stderr(robot, r"first command")
    node = RosNode("/lca_test/rviz")
    try:
        pub = node.create_publisher(PoseStamped, TOPICS["/goal_pose"].name)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert pub.get_subscription_count() >= 1  # the plant reads RViz's /goal_pose
        goal = PoseStamped()
        goal.header.frame_id, goal.pose.position.x, goal.pose.position.y = "odom", 1.0, 1.5
        pub.publish(goal)
        _wait_log(plant_log, r"ignored goal \[1\.0, 1\.5[^\]]*\]: goal in frame 'odom', the odometry's is 'map'")
        goal.header.frame_id = "map"
        pub.publish(goal)
        _wait_log(plant_log, r"new goal \[1\.0, 1\.5[^\]]*\]: new solve from the current state")
    finally:
        node.shutdown()
    out, _ = graph.communicate(timeout=300)
    cl = json.loads(out)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl  # at the new goal (its success radius)
    _, _, where = _done(_exit_log(robot))
    assert np.hypot(where[0] - 1.0, where[1] - 1.5) <= 0.5, where


def test_only_a_unicycle_drives_a_robot_and_it_is_said_before_anything_starts(run_cli):
    for args in (["launch", "cartpole", "--set", "plant_interface=robot"], ["run", "robot", "cartpole"],
                 ["run", "plant", "cartpole", "--set", "plant_interface=robot"]):
        out = run_cli(*args)
        assert out.returncode == 2, (args, out.stderr)
        assert "needs a unicycle problem" in out.stderr and "cartpole is not one" in out.stderr, out.stderr


def test_mpc_re_solves_from_the_noisy_robots_odometry_and_reaches_the_goal(cli, wait_stderr):
    robot = _robot(cli, wait_stderr, "unicycle", "robot_noise_std=0.002")
    cl = launch("unicycle", mpc=True, overrides={"plant_interface": "robot"}, verbose=False)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl
    assert cl["mpc_solves"] >= 5 and cl["robot"]["commands"] == cl["steps"] + 1  # every step, then the stop
    assert int(re.search(STOPPED, _exit_log(robot))[1]) == cl["steps"] + 1
