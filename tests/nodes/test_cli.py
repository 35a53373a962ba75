"""``lca-ros launch/topic/node`` as a user runs them: separate processes on loopback DDS."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]




def test_echo_hz_node_list_on_a_running_graph(cli, run_cli, wait_stderr):
    _run = run_cli
    graph = cli("launch", "unicycle", "--mpc", "--mpc-mode", "receding", "--set", "mpc_steps=3000", "--json")
    wait_stderr(graph, r"graph ready")
    echo = _run("topic", "echo", "/lca/plant/state", "--once", "--timeout", "60")
    assert echo.returncode == 0, echo.stderr
    assert "state_dim: 3" in echo.stdout and echo.stdout.endswith("---\n")
    ref = _run("topic", "echo", "/lca/reference", "--once", "--timeout", "60")
    assert ref.returncode == 0 and "ref_dim: 3" in ref.stdout
    hz = _run("topic", "hz", "/lca/plant/state", "--duration", "3")
    rates = [float(v) for v in re.findall(r"average rate: ([0-9.]+)", hz.stdout)]
    assert hz.returncode == 0 and rates, hz.stdout + hz.stderr
    assert 10.0 < rates[-1] < 80.0  # plant_rate_hz = 50 on a loaded 2-core machine
    nodes = _run("node", "list", "--wait", "4").stdout.split()
    assert {"/lca/planner", "/lca/tracker", "/lca/dual", "/lca/plant", "/lca/launcher"} <= set(nodes)
    topics = _run("topic", "list", "--wait", "4").stdout.split()
    assert {"/lca/solve_request", "/lca/reference", "/lca/trajectory", "/lca/dual", "/lca/plant/state",
            "/lca/plant/summary", "/lca/viz/reference_path", "/lca/viz/executed_path"} <= set(topics)
    graph.send_signal(signal.SIGINT)  # Ctrl-C: the launcher tears the graph down
    assert _stop_or_explain(graph) == 130


def test_ctrl_c_stops_a_launch_that_inherited_it_ignored(cli, wait_stderr):
    """A job a script starts in the background inherits SIGINT ignored; `kill -INT` still stops it."""
    graph = cli("launch", "unicycle", "--mpc", "--mpc-mode", "receding", "--set", "mpc_steps=3000", sigint_ignored=True)
    wait_stderr(graph, r"graph ready")
    graph.send_signal(signal.SIGINT)
    assert _stop_or_explain(graph) == 130


def _stop_or_explain(proc, timeout: float = 30.0) -> int:
    """The exit code; a process still running after ``timeout`` fails the test with its stderr
    and, through faulthandler, every thread's stack."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        try:
            _, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            _, err = proc.communicate()
        pytest.fail(f"still running {timeout:g} s after Ctrl-C; its stderr:\n{err[-6000:]}")


def _until_ready(graph, wait_stderr):
    """The stderr lines read so far and the node pids, once the launcher says the graph is ready."""
    lines: list[str] = []
    pids = {}
    for _ in range(4):
        m = wait_stderr(graph, r"started (/lca/\w+) \(pid (\d+)\)", lines=lines)
        pids[m.group(1)] = int(m.group(2))
    wait_stderr(graph, r"graph ready", lines=lines)
    return lines, pids


def test_killed_node_is_reported_and_the_rest_stopped(cli, pid_alive, wait_stderr):
    graph = cli("launch", "cartpole", "--set", "node_timeout=20")
    lines, pids = _until_ready(graph, wait_stderr)
    os.kill(pids["/lca/tracker"], signal.SIGKILL)
    rc = graph.wait(timeout=60)
    err = "".join(lines) + graph.stderr.read()
    assert rc == 1, err
    assert "node /lca/tracker died" in err
    time.sleep(0.5)
    assert not [name for name, pid in pids.items() if pid_alive(pid)], "a node process was left running"


def test_launch_bad_input_exit_2(run_cli):
    out = run_cli("launch", "no-such-scenario", "--quiet")
    assert out.returncode == 2 and "unknown scenario" in out.stderr


def test_mpc_on_a_time_varying_problem_exit_2(run_cli):
    """Refused, naming what varies, by the launcher and by a plant run on its own."""
    for cmd in (("launch", "linear2d", "--mpc", "--mpc-mode", "receding", "--quiet"),
                ("run", "plant", "linear2d", "--mpc", "--mpc-mode", "receding")):
        out = run_cli(*cmd)
        assert out.returncode == 2 and "stage cost (Q_t, g_t) changes with t" in out.stderr, out.stderr


def test_launch_json_like_solve(run_cli):
    _run = run_cli
    out = _run("launch", "linear2d", "--json", "--quiet", timeout=200)
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    ref = json.loads(_run("solve", "linear2d", "--json").stdout)
    assert s["admm_iterations"] == ref["admm_iterations"] and s["converged"] is True
    assert set(ref) - {"wall_time_s"} <= set(s) and "closed_loop" in s
    assert max(abs(a - b) for xa, xb in zip(s["x"], ref["x"]) for a, b in zip(xa, xb)) < 1e-9


def test_silent_node_is_named_after_node_timeout(cli, pid_alive, wait_stderr):
    graph = cli("launch", "cartpole", "--set", "node_timeout=3")
    lines, pids = _until_ready(graph, wait_stderr)
    os.kill(pids["/lca/tracker"], signal.SIGSTOP)  # alive but silent
    rc = graph.wait(timeout=60)
    err = "".join(lines) + graph.stderr.read()
    assert rc == 1, err
    # what was seen (issue 29): its lease ran out and its signed signs of life stopped, or (stopped
    # within an assertion period of its readiness, as the first request came) none ever arrived
    assert ("node /lca/tracker lost (its liveliness lease (3 s) ran out and no signed sign of life came for" in err
            or "node /lca/tracker lost (it never became alive: no sign of life of its own (signed) arrived" in err), err
    time.sleep(0.5)
    assert not [name for name, pid in pids.items() if pid_alive(pid)], "a node process was left running"


def test_a_closed_loop_that_goes_non_finite_exits_4_with_the_json(run_cli):
    """An input gain of 1e200 drives the plant's state to infinity in two steps: the run stops there,
    the JSON keeps what was computed, one line names the step, the node and the last finite state."""
    out = run_cli("launch", "unicycle", "--quiet", "--json", "--set", "mismatch={u_gain: 1e200}", timeout=300)
    assert out.returncode == 4, out.stderr[-2000:]
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "the closed loop stopped at step 2" in lines[0] and "/lca/plant" in lines[0], lines
    cl = json.loads(out.stdout)["closed_loop"]
    assert cl["stop_reason"] == "non_finite" and cl["steps"] == 2 and cl["non_finite"]["step"] == 2
    assert cl["terminal_error"] is None and cl["success"] is False
    assert all(np.isfinite(cl["non_finite"]["last_finite_state"]))


@pytest.mark.parametrize("frozen", ["/lca/planner", "/lca/dual"])
def test_frozen_node_is_named_during_mpc(cli, run_cli, pid_alive, wait_stderr, frozen):
    """A stopped layer node is a fault even while the plant keeps stepping (its PlantState
    messages are no answer from the solvers): named after node_timeout, every process stopped."""
    graph = cli("launch", "unicycle", "--mpc", "--mpc-mode", "receding", "--set", "mpc_steps=3000", "--set",
                "node_timeout=3")
    lines, pids = _until_ready(graph, wait_stderr)
    echo = run_cli("topic", "echo", "/lca/plant/state", "--once", "--timeout", "60")
    assert echo.returncode == 0, echo.stderr  # the closed loop runs: the first solve is done
    os.kill(pids[frozen], signal.SIGSTOP)
    t0 = time.monotonic()
    try:
        rc = graph.wait(timeout=60)
    finally:
        if pid_alive(pids[frozen]):
            os.kill(pids[frozen], signal.SIGCONT)
    elapsed = time.monotonic() - t0
    err = "".join(lines) + graph.stderr.read()
    assert rc == 1, err
    assert f"node {frozen} lost (its liveliness lease (3 s) ran out and no signed sign of life came for" in err
    assert elapsed < 3 + 5 + 5, elapsed  # node_timeout, a re-solve boundary, the teardown's grace
    time.sleep(0.5)
    assert not [name for name, pid in pids.items() if pid_alive(pid)], "a node process was left running"


def test_without_a_launcher_the_plant_ends_its_run_when_a_layer_node_is_stopped(cli, run_cli, wait_stderr, tmp_path):
    """Four `lca-ros run` processes (as `ros2 launch`) sharing a key file: the plant watches the
    layer nodes' liveliness; a stopped planner ends its run within node_timeout, its summary says
    why (stop_reason node_lost, success false), and the other nodes log the loss."""
    from lca_ros.graph.auth import KEY_ENV, new_key, write_key

    key = write_key(tmp_path / "graph.key", new_key())
    common = ("unicycle", "--set", "node_timeout=3", "--set", "graph_id=77")
    env = {KEY_ENV: str(key)}
    nodes = {n: cli("run", n, *common, env=env) for n in ("planner", "tracker", "dual")}
    plant = cli("run", "plant", *common, "--mpc", "--mpc-mode", "receding", "--set", "mpc_steps=100000", env=env)
    lines = []
    wait_stderr(plant, r"solver nodes ready", lines=lines)
    m = wait_stderr(nodes["planner"], r"started \(unicycle.* pid (\d+)\)")
    echo = run_cli("topic", "echo", "/lca/plant/state", "--once", "--timeout", "60")
    assert echo.returncode == 0, echo.stderr  # the closed loop runs (a re-solve every 0.1 s)
    t0 = time.monotonic()
    os.kill(int(m.group(1)), signal.SIGSTOP)
    try:
        end = wait_stderr(plant, r"ending the run at step (\d+): node /lca/planner lost \(its liveliness lease",
                          lines=lines, timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        os.kill(int(m.group(1)), signal.SIGCONT)
    logs = {}
    for name, proc in (("plant", plant), ("dual", nodes["dual"])):  # the rest of their logs
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        logs[name] = proc.stderr.read()
    done = re.search(r"closed loop done: (\{.*\})", logs["plant"])
    assert done, logs["plant"]
    dual_log = logs["dual"]
    assert elapsed <= 3.0 + 1.0, elapsed  # the lease, and a spin of the plant
    s = json.loads(done.group(1))
    assert s["stop_reason"] == "node_lost" and s["lost_node"] == "/lca/planner" and s["success"] is False
    assert s["steps"] == int(end.group(1)) and s["mpc_solves"] >= 5, s
    assert "node /lca/planner lost: its liveliness lease (3 s) ran out" in dual_log, dual_log
    assert not any("no message key" in line for line in lines)


def test_echo_that_times_out_says_so(run_cli):
    """A topic with a publisher that sends nothing (a stalled graph): exit 1 with the reason."""
    from lca_ros.graph.node import RosNode
    from lca_ros.nodes.protocol import String

    node = RosNode("/lca/test_quiet")
    try:
        node.create_publisher(String, "/lca/quiet")
        out = run_cli("topic", "echo", "/lca/quiet", "--once", "--timeout", "3")
    finally:
        node.shutdown()
    assert out.returncode == 1
    assert out.stderr.strip().splitlines()[-1] == "lca-ros: error: /lca/quiet: 0 of 1 message(s) within 3 s", out.stderr
