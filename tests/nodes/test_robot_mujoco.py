"""The graph drives the MuJoCo base (``lca-ros run robot unicycle-base --set robot_sim=mujoco``):
real node processes over DDS, Twist on /cmd_vel and Odometry on /odom only.

Lockstep with the chassis' true pose as odometry and in real time with the wheels' dead reckoning,
the base reaches the goal (measured: terminal error 0.079 and 0.072, the tolerance 0.15 states
what the physics costs over the kinematic robot's 0.05); the encoders stay within 2 cm of the
truth on a floor that grips. Shrinking MPC holds unicycle-base-corridor's corridor on the base with a
margin of two measured one-step errors. A model too fine to step in real time counts its overruns in the
robot's exit line; a model without the base's joints, or no model, is refused before it starts.
"""

from __future__ import annotations

import json
import re
import signal
import time

import numpy as np
import pytest

from lca_ros.api.launcher import launch
from lca_ros.graph.node import RosNode
from lca_ros.graph.topics import TOPICS
from lca_ros.scenarios.data import sim_dir

pytestmark = [pytest.mark.graph, pytest.mark.timeout(600)]

TARGET = "unicycle-base"
GOAL = (3.0, 2.0)
TOLERANCE = 0.15  # m from the goal (x, y): measured 0.072 to 0.079 (docs/robot.md)
DONE = (r"robot done: (\d+) commands, (\d+) steps, max \|v\| \S+, max \|omega\| \S+, at \[([^\]]*)\]"
        r"(?:; its encoders said \[([^\]]*)\])?(?:; (\d+) overrun\(s\) of the \S+ s step(?: \(worst \S+ s late\))?, "
        r"real-time factor (\S+))?")


def _robot(cli, wait_stderr, *sets, target=TARGET):
    proc = cli("run", "robot", target, "--set", "robot_sim=mujoco", *[a for s in sets for a in ("--set", s)])
    wait_stderr(proc, r"robot at \[", timeout=120)
    return proc


def _done(proc) -> re.Match:
    """The robot's exit line, after SIGINT."""
    proc.send_signal(signal.SIGINT)
    log = proc.communicate(timeout=60)[1]
    m = re.search(DONE, log)
    assert m, log
    return m


def _floats(text: str) -> np.ndarray:
    return np.array([float(v) for v in text.split(",")])


def test_lockstep_the_graph_drives_the_base_to_the_goal_on_its_true_pose(cli, wait_stderr):
    robot = _robot(cli, wait_stderr, "robot_lockstep=true")
    cl = launch(TARGET, overrides={"plant_interface": "robot", "odom_lockstep": True}, verbose=False)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl
    assert cl["steps"] == 50 and cl["terminal_error"] < TOLERANCE, cl
    assert cl["robot"]["commands"] == 51 and cl["robot"]["max_abs_command"][0] <= 1.0
    m = _done(robot)
    where = _floats(m[3])  # the chassis' truth, after the stop
    assert np.hypot(where[0] - GOAL[0], where[1] - GOAL[1]) < TOLERANCE, where
    assert m[5] is None  # lockstep: no deadlines, no overruns


def test_lockstep_shrinking_mpc_holds_the_corridor_on_the_base_at_the_default_margin(
        cli, run_cli, wait_stderr, tmp_path):
    """unicycle-base-corridor, ic 0, the plant's default mpc_margin: the plant measures the base's model error
    from its odometry, its deviation from the plan's state along the corridor's normals (0.151, more than its
    largest one-step error, 0.071: the base's lag adds up between re-solves), and plans each re-solve inside the
    corridor by it: no step leaves it, the goal reached. (At margin 0 the same run leaves it on 5 steps by
    0.10; with the one-step error as the margin it left on 4 by 0.073: docs/mujoco.md.) ``--render`` draws the
    run afterwards on the base's model, a frame per state."""
    target, gif = "unicycle-base-corridor", tmp_path / "run.gif"
    robot = _robot(cli, wait_stderr, "robot_lockstep=true", target=target)
    out = run_cli("launch", target, "--mpc", "--quiet", "--json", "--render", str(gif),
                  *[a for s in ("plant_interface=robot", "odom_lockstep=true", "mpc_lockstep=true")
                    for a in ("--set", s)], timeout=300)
    _done(robot)
    assert out.returncode == 0, out.stderr[-3000:]
    cl = json.loads(out.stdout)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"] and cl["terminal_error"] < TOLERANCE, cl
    assert cl["mpc_solves"] >= 9 and 0.1 < cl["model_error"] < 0.25, cl  # measured on the odometry, not 0
    assert cl["constraint_violations"] == 0, cl
    from PIL import Image

    frames = cl["steps"] + 1
    assert f"rendered {frames} frames to {gif}" in out.stderr
    with Image.open(gif) as im:  # (Pillow merges a still base's equal frames into one of their summed duration)
        assert im.size == (480, 360) and 1 < im.n_frames <= frames
        shown = 0
        for k in range(im.n_frames):
            im.seek(k)
            shown += im.info["duration"]
    assert shown == frames * 100  # a frame per state, dt = 0.1 s each


def test_real_time_on_the_encoders_it_reaches_the_goal_and_they_stay_near_the_truth(cli, wait_stderr):
    robot = _robot(cli, wait_stderr, "robot_odom_source=encoders")
    cl = launch(TARGET, overrides={"plant_interface": "robot"}, verbose=False)["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl
    assert cl["terminal_error"] < TOLERANCE, cl
    m = _done(robot)
    truth, encoders = _floats(m[3]), _floats(m[4])
    assert np.hypot(truth[0] - GOAL[0], truth[1] - GOAL[1]) < TOLERANCE, truth
    assert np.hypot(*(truth - encoders)[:2]) < 0.02 and abs(truth[2] - encoders[2]) < 0.02  # measured 1.4 mm, 6.5 mrad
    assert int(m[2]) > 100 and m[5] is not None  # it ran at 50 Hz and said how many deadlines it missed


def test_a_model_too_fine_for_real_time_counts_its_overruns(cli, wait_stderr, tmp_path):
    fine = tmp_path / "fine.xml"  # 10,000 physics steps per 0.02 s tick: 0.1 s or more of work
    fine.write_text((sim_dir() / "models" / "diffdrive.xml").read_text().replace('timestep="0.002"',
                                                                                  'timestep="0.000002"'))
    robot = _robot(cli, wait_stderr, f"robot_model={fine}")
    time.sleep(5.0)
    m = _done(robot)
    assert int(m[2]) >= 2 and int(m[5]) >= 1 and float(m[6]) < 0.5, m[0]  # counted; the physics fell behind the clock


def test_a_model_that_does_not_fit_or_is_missing_is_refused_naming_what(run_cli, tmp_path):
    model = (sim_dir() / "models" / "diffdrive.xml").read_text()
    bad = tmp_path / "bad.xml"

    def run(text):
        bad.write_text(text)
        return run_cli("run", "robot", TARGET, "--set", "robot_sim=mujoco", "--set", f"robot_model={bad}")

    out = run(model.replace('"right_wheel"', '"rw"'))  # the hinge renamed (and its motor with it)
    assert out.returncode == 2 and "the diff-drive model lacks joint 'right_wheel' (it needs" in out.stderr, out.stderr
    out = run(model.replace('name="left_motor" joint="left_wheel"', 'name="left_motor" joint="right_wheel"'))
    assert out.returncode == 2 and "actuator 'left_motor' does not drive joint 'left_wheel'" in out.stderr, out.stderr
    out = run_cli("run", "robot", TARGET, "--set", "robot_sim=mujoco", "--set", f"robot_model={tmp_path / 'no.xml'}")
    assert out.returncode == 2 and "no.xml: no such file" in out.stderr, out.stderr


def test_a_state_that_goes_non_finite_ends_the_robot_with_exit_4_naming_the_step(cli, wait_stderr, tmp_path):
    wild = tmp_path / "wild.xml"  # motors of gain 1e12: the first command's torque makes qacc huge
    wild.write_text((sim_dir() / "models" / "diffdrive.xml").read_text()
                    .replace('kv="1" forcerange="-0.4 0.4"', 'kv="1e12" forcerange="-1e13 1e13"'))
    robot = _robot(cli, wait_stderr, f"robot_model={wild}", "robot_lockstep=true")
    node = RosNode("/lca_test/teleop")
    try:
        pub = node.publisher(TOPICS["/cmd_vel"])
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        msg = pub.msg_type()
        msg.linear.x = 1.0
        pub.publish(msg)
        m = wait_stderr(robot, r"step 1: the MuJoCo base's state went non-finite at t = (\S+) s \(mjWARN_BADQACC\); "
                               r"last finite pose \[", timeout=60)
    finally:
        node.shutdown()
    assert 0 < float(m[1]) <= 0.1
    assert robot.wait(timeout=60) == 4  # lca-ros's non-finite exit code
