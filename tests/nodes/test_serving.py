"""The serving graph on real processes: ``lca-ros launch SCENARIO --serve``, its Solve action through
:class:`lca_ros.client.GraphClient` and ``lca-ros solve --graph``, cancel, the queue, malformed goals,
the lifecycle (driven through the lifecycle_msgs services), /diagnostics, a robot, and Ctrl-C."""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from lca_ros import api, scenarios
from lca_ros.client import GoalRejected, GraphClient

pytestmark = [pytest.mark.graph, pytest.mark.timeout(420)]

#: a solve that runs to max_iters (1000 ADMM iterations: seconds through the graph)
LONG = dict(tol=1e-300)


class Serving:
    """A serving graph started by ``lca-ros launch ... --serve`` in namespace ``ns``, and a client."""

    def __init__(self, cli, wait_stderr, ns: str, *args: str) -> None:
        self.ns = ns
        self.pids: dict = {}
        self.proc = cli("launch", *args, "--serve", "--namespace", ns)
        self.lines: list = []
        wait_stderr(self.proc, r"serving .* after", timeout=240, lines=self.lines)
        self.client = GraphClient(ns, server_timeout=30)
        self.client.wait_until_serving()  # (the plant serves once it has seen every layer node active)

    def close(self) -> None:
        self.client.close()


def reference(ic: int, **overrides):
    spec = api.resolve("unicycle", ic=ic, overrides={"fused": False, **overrides})
    return spec, api.solve(spec)


@pytest.fixture(scope="module")
def graph(module_cli, wait_stderr):
    """One serving unicycle graph for the tests that leave it as they found it."""
    g = Serving(module_cli, wait_stderr, "/srv", "unicycle")
    yield g
    g.close()


def answer_of(g, ic: int, **kw):
    spec = api.resolve("unicycle", ic=ic)
    return g.client.solve(spec.problem.x0, problem=spec.problem, **kw)


def test_starts_in_a_row_equal_the_layered_solve_and_do_not_depend_on_the_goal_before(graph):
    answers = {}
    for ic in (3, 5, 3):  # ic 3 again after 5: the same answer
        a = answer_of(graph, ic)
        assert a.status == "succeeded" and a.stop_reason == "converged"
        _, ref = reference(ic)
        assert a.result.iterations == ref.iterations
        assert np.max(np.abs(a.result.x - ref.x)) <= 1e-9 and np.max(np.abs(a.result.u - ref.u)) <= 1e-9
        assert a.result.oracle_calls == ref.oracle_calls
        answers.setdefault(ic, []).append(a.result.x)
    assert np.array_equal(answers[3][0], answers[3][1])


def test_the_cli_prints_what_the_in_process_solve_prints(graph, run_cli):
    out = run_cli("solve", "unicycle", "--graph", graph.ns, "--ic", "2", "--json")
    assert out.returncode == 0, out.stderr
    mine = json.loads(out.stdout)
    ref = json.loads(run_cli("solve", "unicycle", "--ic", "2", "--set", "fused=false", "--json").stdout)
    assert set(mine) == set(ref)
    for k in ("converged", "stop_reason", "admm_iterations", "oracle_calls", "success", "method", "scenario"):
        assert mine[k] == ref[k], k
    assert np.max(np.abs(np.asarray(mine["x"]) - np.asarray(ref["x"]))) <= 1e-9
    assert "unverified (no LCA_ROS_KEY_FILE)" in out.stderr and "lca-ros: unicycle:" in out.stderr  # progress
    batch = run_cli("solve", "unicycle", "--graph", graph.ns, "--ic", "0:3", "--set", "tol=1e-3")
    assert batch.returncode == 0 and "3 starts, 3 converged" in batch.stdout, batch.stderr
    other = run_cli("solve", "unicycle", "--graph", graph.ns, "--set", "rho=3")
    assert other.returncode == 2 and "rho: 3" in other.stderr, other.stderr
    none = run_cli("solve", "unicycle", "--graph", "/nobody", "--graph-timeout", "2")
    assert none.returncode == 1 and "no answer from /nobody/solve" in none.stderr
    assert graph.client.server_info()["serving"] == "yes"


def test_an_executed_goal_runs_the_closed_loop(graph):
    a = answer_of(graph, 1, execute=True)
    assert a.status == "succeeded" and a.closed_loop["success"] and a.closed_loop["steps"] == 20
    spec, ref = reference(1)
    assert np.max(np.abs(a.result.x - ref.x)) <= 1e-9
    # the in-process closed loop of the same solution: the same figures
    loop = api.closed_loop(spec, ref)
    assert abs(loop["terminal_error"] - a.closed_loop["terminal_error"]) <= 1e-9


def _child_cpu_s(parent: int, role: str) -> float:
    """CPU seconds (user + system) so far of ``parent``'s child process ``lca_ros run ROLE``."""
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            stat = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()
            cmd = Path(f"/proc/{d}/cmdline").read_text().split("\0")
        except OSError:
            continue
        if int(stat[1]) == parent and "run" in cmd and cmd[cmd.index("run") + 1] == role:
            return (int(stat[11]) + int(stat[12])) / os.sysconf("SC_CLK_TCK")
    raise AssertionError(f"no {role} process under {parent}")


def test_a_running_goal_is_executing_and_its_plant_does_not_spin_while_it_waits(graph):
    """While a goal's solve runs, its status is EXECUTING and the plant is mostly idle: it only
    takes each Dual. (An execute coroutine awaiting the solve made rclpy 7.1.6's EventsExecutor
    run it again and again: the plant took a whole core, 3.9 ms of CPU per ADMM iteration, from the
    layer nodes; now about 0.6.)"""
    from action_msgs.msg import GoalStatus

    spec = api.resolve("unicycle", ic=0)
    c = graph.client
    before, t0 = _child_cpu_s(graph.proc.pid, "plant"), time.monotonic()
    handle = c.send(c.goal(spec.problem.x0, max_iters=300, tol=1e-300))
    seen = set()
    future = handle.get_result_async()
    while not future.done():
        seen.add(handle.status)
        c.spin(0.01)
    wall, cpu = time.monotonic() - t0, _child_cpu_s(graph.proc.pid, "plant") - before
    assert future.result().result.iterations == 300
    assert GoalStatus.STATUS_EXECUTING in seen, seen
    assert cpu < 0.5 * wall, f"the plant took {cpu:.2f} s of CPU over the goal's {wall:.2f} s"


def test_cancel_mid_solve_then_a_new_goal(graph):
    feedback = []
    spec = api.resolve("unicycle", ic=4)
    handle = graph.client.send(graph.client.goal(spec.problem.x0, **LONG), on_feedback=feedback.append)
    deadline = time.monotonic() + 60
    while not any(f.iteration >= 5 for f in feedback) and time.monotonic() < deadline:
        graph.client.spin()
    assert any(f.iteration >= 5 for f in feedback), "no feedback past iteration 5"
    t0 = time.monotonic()
    graph.client.cancel(handle)
    a = graph.client.result(handle, spec.problem, timeout=30)
    assert a.status == "canceled" and a.stop_reason == "canceled" and time.monotonic() - t0 < 5
    assert max(f.iteration for f in feedback) < 1000
    assert 5 <= a.message.iterations < 1000 and a.result is None  # what it did until then; no trajectory
    b = answer_of(graph, 4)  # the graph is ready for the next goal, and its answer is its own
    _, ref = reference(4)
    assert b.status == "succeeded" and b.result.iterations == ref.iterations
    assert np.max(np.abs(b.result.x - ref.x)) <= 1e-9


def test_the_queue_is_bounded_and_each_client_gets_its_own_answers(graph):
    spec = api.resolve("unicycle", ic=0)
    handles = [graph.client.send(graph.client.goal(spec.problem.x0, **LONG))]
    handles += [graph.client.send(graph.client.goal(api.resolve("unicycle", ic=k).problem.x0)) for k in range(8)]
    with pytest.raises(GoalRejected) as e:
        graph.client.send(graph.client.goal(spec.problem.x0))
    assert e.value.reason.startswith("queue_full"), e.value.reason
    graph.client.cancel(handles[0])
    answers = [graph.client.result(h, api.resolve("unicycle", ic=k).problem, timeout=120)
               for k, h in enumerate(handles[1:])]
    for k, a in enumerate(answers):  # FIFO after the canceled one, each its own start's answer
        _, ref = reference(k)
        assert a.status == "succeeded" and a.result.iterations == ref.iterations, k
        assert np.max(np.abs(a.result.x - ref.x)) <= 1e-9


@pytest.mark.parametrize("goal, reason", [
    (dict(x0=[0.0, 0.0]), "x0 has 2 values, the state is 3-D"),
    (dict(x0=[0.0, float("nan"), 0.0]), "x0 is not finite"),
    (dict(goal=[1e9, 0.0]), "goal [1000000000.0, 0.0]"),
    (dict(tol=-1.0), "tol must be a finite number >= 0"),
])
def test_a_malformed_goal_is_rejected_with_its_reason(graph, goal, reason):
    with pytest.raises(GoalRejected) as e:
        graph.client.send(graph.client.goal(**goal))
    assert reason in (e.value.reason or ""), e.value.reason


def test_a_negative_deadline_is_rejected(graph):
    g = graph.client.goal()
    g.deadline.sec = -1
    with pytest.raises(GoalRejected, match="deadline must be a positive duration"):
        graph.client.send(g)


@pytest.fixture
def lifecycle(graph):
    """``change(node, label)`` / ``state(node)`` through the node's lifecycle_msgs services."""
    from lca_ros.api.manager import LifecycleManager

    names = [f"{graph.ns}/{r}" for r in ("planner", "tracker", "dual", "plant")]
    mgr = LifecycleManager(graph.client._node, names, graph.client.spin)
    mgr.wait_for_services(30)  # (a request sent before its server is matched is not heard)
    yield mgr
    for n, s in mgr.states().items():  # leave the graph serving
        if s == "inactive":
            mgr.transition("activate", [n])


def test_deactivating_a_layer_aborts_the_goal_and_activating_serves_again(graph, lifecycle):
    spec = api.resolve("unicycle", ic=2)
    handle = graph.client.send(graph.client.goal(spec.problem.x0, **LONG))
    time.sleep(0.5)
    tracker = f"{graph.ns}/tracker"
    lifecycle.transition("deactivate", [tracker])
    assert lifecycle.states()[tracker] == "inactive"
    a = graph.client.result(handle, spec.problem, timeout=30)
    assert a.status == "aborted" and a.detail == f"layer_inactive:{tracker}", (a.status, a.detail)
    with pytest.raises(GoalRejected, match=f"layer_inactive:{tracker}"):
        graph.client.send(graph.client.goal(spec.problem.x0))
    lifecycle.transition("activate", [tracker])
    deadline = time.monotonic() + 10
    while True:
        try:
            b = answer_of(graph, 2)
            break
        except GoalRejected:
            assert time.monotonic() < deadline, "not serving again within 10 s"
            time.sleep(0.2)
    _, ref = reference(2)
    assert b.status == "succeeded" and np.max(np.abs(b.result.x - ref.x)) <= 1e-9


def test_every_node_reports_on_diagnostics(graph):
    from lca_ros.graph.msgs import message_class

    seen: dict = {}
    node = graph.client._node.rclpy_node
    sub = node.create_subscription(message_class("diagnostic_msgs/msg/DiagnosticArray"), "/diagnostics",
                                   lambda m: seen.update({s.name: s for s in m.status}), 10)
    names = {f"{graph.ns}/{r}" for r in ("planner", "tracker", "dual", "plant")}
    deadline = time.monotonic() + 15
    while not names <= set(seen) and time.monotonic() < deadline:
        graph.client.spin(0.1)
    node.destroy_subscription(sub)
    assert names <= set(seen), sorted(seen)
    plant = seen[f"{graph.ns}/plant"]
    values = {kv.key: kv.value for kv in plant.values}
    assert plant.level == b"\x00" and plant.hardware_id == f"{graph.ns}/plant", plant.message
    assert values["serving"] == "yes" and values["state"] == "active" and "queue_length" in values


def test_a_stopped_node_turns_diagnostics_to_error_naming_it_and_ctrl_c_leaves_no_process(cli, wait_stderr,
                                                                                          pid_alive):
    g = Serving(cli, wait_stderr, "/srvstop", "unicycle", "--set", "node_timeout=3")
    try:
        pids = {}
        for line in g.lines:
            if "started /srvstop/" in line:
                name = line.split("started ")[1].split()[0]
                pids[name] = int(line.split("(pid ")[1].split(")")[0])
        assert len(pids) == 4, g.lines
        from lca_ros.graph.msgs import message_class

        status: dict = {}
        node = g.client._node.rclpy_node
        node.create_subscription(message_class("diagnostic_msgs/msg/DiagnosticArray"), "/diagnostics",
                                 lambda m: status.update({s.name: s for s in m.status}), 10)
        deadline = time.monotonic() + 20  # the plant's watch has seen the tracker alive (a writer is alive to a
        while time.monotonic() < deadline:  # reader only from an assertion after they matched)
            g.client.spin(0.1)
            p = status.get("/srvstop/plant")
            if p is not None and "/srvstop/tracker" in {kv.key: kv.value for kv in p.values}.get("watched_alive", ""):
                break
        os.kill(pids["/srvstop/tracker"], signal.SIGSTOP)
        try:
            deadline = time.monotonic() + 20
            while time.monotonic() < deadline:
                g.client.spin(0.1)
                p = status.get("/srvstop/plant")
                if p is not None and p.level == b"\x02":
                    break
            p = status["/srvstop/plant"]
            assert p.level == b"\x02" and "/srvstop/tracker" in p.message, p.message
            with pytest.raises(GoalRejected, match="node_lost:/srvstop/tracker"):
                g.client.send(g.client.goal())
        finally:
            os.kill(pids["/srvstop/tracker"], signal.SIGCONT)
        g.proc.send_signal(signal.SIGINT)
        assert g.proc.wait(timeout=60) == 0
        deadline = time.monotonic() + 10
        while any(pid_alive(p) for p in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [n for n, p in pids.items() if pid_alive(p)]
    finally:
        g.close()


def test_a_robot_goal_drives_the_stand_in_robot_and_cancel_stops_it_with_a_zero_twist(cli, wait_stderr):
    from lca_ros.graph.msgs import message_class

    robot = cli("run", "robot", "unicycle")
    wait_stderr(robot, r"started")
    g = Serving(cli, wait_stderr, "/srvbot", "unicycle", "--set", "plant_interface=robot")
    try:
        twists = []
        node = g.client._node.rclpy_node
        node.create_subscription(message_class("geometry_msgs/msg/Twist"), "/cmd_vel",
                                 lambda m: twists.append((m.linear.x, m.angular.z)), 50)
        with pytest.raises(GoalRejected, match="odometry"):
            g.client.send(g.client.goal(x0=[0.0, 0.0, 0.0], execute=True))
        a = g.client.solve(execute=True, problem=api.resolve("unicycle").problem, timeout=120)
        assert a.status == "succeeded" and a.closed_loop["success"], a.closed_loop
        assert a.closed_loop["robot"]["commands"] >= 20 and twists[-1] == (0.0, 0.0)
        feedback = []
        handle = g.client.send(g.client.goal(execute=True), on_feedback=feedback.append)
        deadline = time.monotonic() + 60
        while not any(f.executing and f.step >= 3 for f in feedback) and time.monotonic() < deadline:
            g.client.spin()
        n = len(twists)
        g.client.cancel(handle)
        b = g.client.result(handle, timeout=30)
        assert b.status == "canceled"
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:
            g.client.spin()
        assert len(twists) > n and twists[-1] == (0.0, 0.0)
        assert b.closed_loop is None  # stopped before the run ended: no summary
    finally:
        g.close()


def test_with_the_key_a_result_verifies_and_a_tampered_one_does_not_and_ctrl_c_exits_zero(cli, wait_stderr, tmp_path,
                                                                                             monkeypatch):
    from lca_ros.graph.auth import KEY_ENV, new_key, write_key

    key = write_key(tmp_path / "graph.key", new_key())
    g = Serving(lambda *a: cli(*a, env={KEY_ENV: str(key)}), wait_stderr, "/srvkey", "linear2d")
    try:
        assert g.client.key is None and g.client.server_info()["verified"] is False
        monkeypatch.setenv(KEY_ENV, str(key))
        keyed = GraphClient("/srvkey", server_timeout=30)
        try:
            problem = api.resolve("linear2d").problem
            info = keyed.wait_until_serving()
            assert info["verified"] and info["authenticated"]
            a = keyed.solve(problem.x0, problem=problem)
            assert a.status == "succeeded" and a.verified is True
            msg = a.message
            msg.iterations += 1  # altered on the way: the signature no longer holds
            assert keyed.answer(4, msg, problem).verified is False
            assert g.client.solve(problem.x0, problem=problem).verified is None  # no key: unverified
        finally:
            keyed.close()
    finally:
        g.close()
    g.proc.send_signal(signal.SIGINT)
    try:
        assert g.proc.wait(timeout=60) == 0
    except subprocess.TimeoutExpired:
        pytest.fail("the serving launcher did not stop within 60 s of SIGINT")

def test_a_goal_deadline_ends_the_solve_with_its_reason(graph):
    spec = api.resolve("unicycle", ic=6)
    a = graph.client.solve(spec.problem.x0, problem=spec.problem, deadline=0.3, **LONG)
    assert a.status == "succeeded" and a.stop_reason == "deadline" and a.result.history["stop_reason"] == "deadline"
    assert 0 < a.result.iterations < 1000 and a.result.wall_time_s < 1.0
    b = graph.client.solve(spec.problem.x0, problem=spec.problem, max_iters=7, **LONG)
    assert b.stop_reason == "max_iters" and b.result.iterations == 7
    _, ref = reference(6, max_iters=7, **LONG)
    assert np.max(np.abs(b.result.x - ref.x)) <= 1e-9  # a per-goal limit is the in-process option


def test_a_managed_node_runs_every_transition_and_shutdown_exits_zero(cli, wait_stderr):
    """``lca-ros run dual unicycle --serve``: unconfigured, configure (built, then alive), activate,
    deactivate, cleanup (its entities gone), configure again, shutdown: the process exits 0."""
    from lca_ros.api.manager import LifecycleManager
    from lca_ros.graph.node import RosNode

    proc = cli("run", "dual", "unicycle", "--serve", "--ros-args", "-r", "__ns:=/lc")
    wait_stderr(proc, r"managed: unconfigured")
    node = RosNode("/lc_test_manager")
    try:
        mgr = LifecycleManager(node, ["/lc/dual"], node.spin_once)
        mgr.wait_for_services(60)

        def publishers(want: int) -> int:
            """The Dual writers the graph shows, once they are ``want`` (or after 5 s: discovery settles)."""
            deadline = time.monotonic() + 5
            while True:
                n = len(node.rclpy_node.get_publishers_info_by_topic("/lc/dual"))
                if n == want or time.monotonic() > deadline:
                    return n
                node.spin_once(0.1)

        assert mgr.states() == {"/lc/dual": "unconfigured"}
        assert publishers(0) == 0
        for label, state, writers in (("configure", "inactive", 1), ("activate", "active", 1),
                                      ("deactivate", "inactive", 1), ("cleanup", "unconfigured", 0),
                                      ("configure", "inactive", 1)):
            mgr.transition(label, timeout=60)
            assert mgr.states() == {"/lc/dual": state}, label
            assert publishers(writers) == writers, label  # cleanup destroys what configure made
        mgr.transition("shutdown", timeout=30)
        assert proc.wait(timeout=30) == 0
    finally:
        node.shutdown()


def test_sigint_after_sigint_still_exits_zero(cli, wait_stderr):
    """A Ctrl-C under ``ros2 launch`` reaches a node twice: the terminal's, to the whole group, then
    launch's own. SIGINT every 20 ms until the node exits: one lands in the interpreter's teardown,
    which without :func:`~lca_ros.nodes.process.ignore_late_interrupts` ends it with -2 (seen: ros2
    launch logged every node of a serving graph as ``process has died ... exit code -2``)."""
    proc = cli("run", "dual", "unicycle", "--serve", "--ros-args", "-r", "__ns:=/sg")
    wait_stderr(proc, r"managed: unconfigured")
    deadline = time.monotonic() + 60
    sent = 0
    while proc.poll() is None and time.monotonic() < deadline:
        proc.send_signal(signal.SIGINT)
        sent += 1
        time.sleep(0.02)
    assert proc.wait(timeout=30) == 0, f"exit {proc.returncode} after {sent} SIGINTs"
    assert sent >= 2


def test_the_study_graph_row_runs_on_serving_graphs_already_up(graph, cli, wait_stderr):
    """``lca-ros experiment closed-loop --graphs NS``: the graph row's starts go as executed goals to
    the serving graphs of that system among those named; one without ``--mpc`` is refused naming it;
    each start's closed loop is the one the graph answers to the same goal sent on its own."""
    from lca_ros.api.spec import InputError
    from lca_ros.experiments.closed_loop import run_graph_row

    with pytest.raises(InputError, match="/srv serves unicycle without --mpc"):
        run_graph_row("unicycle", 1, 0, graphs=["/srv"])
    with pytest.raises(InputError, match="no graph serving cartpole"):
        run_graph_row("cartpole", 1, 0, graphs=["/srv"])
    g = Serving(cli, wait_stderr, "/srv_mpc", "unicycle", "--mpc", "--set", "mpc_lockstep=true")  # (deterministic)
    try:
        row = run_graph_row("unicycle", 2, 0, graphs=["/srv_mpc"])
        assert row["graphs"] == ["/srv_mpc"] and row["graph_failures"] == [] and row["n_ics"] == 2
        x0 = scenarios.initial_states("unicycle", 2, 0)[1]
        alone = g.client.solve(x0, execute=True).closed_loop
        assert alone["mpc_solves"] > 1
        assert row["terminal_errors"][1] == pytest.approx(alone["terminal_error"], abs=1e-9)
    finally:
        g.close()


def test_graphs_lists_the_serving_graph_with_its_settings_and_health(graph, run_cli):
    out = run_cli("graphs", "--json", "--wait", "2")
    assert out.returncode == 0, out.stderr
    found = {g["namespace"]: g for g in json.loads(out.stdout)["graphs"]}
    mine = found["/srv"]
    info = graph.client.server_info()
    assert mine["scenario"] == "unicycle" and mine["settings_hash"] == info["settings_hash"]
    assert mine["serving"] == "yes" and mine["health"] == "OK" and mine["queue_length"] == 0
    table = run_cli("graphs", "--wait", "2")
    assert table.returncode == 0 and "/srv " in table.stdout and info["settings_hash"] in table.stdout


def goals_completed(g, more_than: int = -1, timeout: float = 240.0) -> int:
    """Graph ``g``'s completed goals from its plant's /diagnostics (1 Hz), once more than
    ``more_than``: a graph killed "mid-sweep" after a fixed sleep was killed before a client
    started on a loaded machine had even read its server_info."""
    from lca_ros.graph.msgs import message_class

    done = [-1]

    def take(m) -> None:
        for st in m.status:
            if st.name == f"{g.ns}/plant":
                done[0] = int({kv.key: kv.value for kv in st.values}.get("goals_completed", 0))

    node = g.client._node.rclpy_node
    sub = node.create_subscription(message_class("diagnostic_msgs/msg/DiagnosticArray"), "/diagnostics", take, 10)
    deadline = time.monotonic() + timeout
    try:
        while done[0] <= more_than:
            assert time.monotonic() < deadline, f"{g.ns} completed {done[0]} goals in {timeout:g} s"
            g.client.spin(0.05)
    finally:
        node.destroy_subscription(sub)
    return done[0]


def test_starts_spread_over_two_graphs_equal_one_process_and_survive_a_lost_graph(graph, cli, wait_stderr, run_cli,
                                                                                  processes, node_env):
    g2 = Serving(cli, wait_stderr, "/srv2", "unicycle")
    try:
        out = run_cli("solve", "unicycle", "--graphs", "/srv,/srv2", "--ic", "0:6", "--json")
        assert out.returncode == 0, out.stderr
        results = json.loads(out.stdout)["results"]
        for k, r in enumerate(results):  # in start order, each its own start's answer
            _, ref = reference(k)
            assert r["admm_iterations"] == ref.iterations and np.max(np.abs(np.asarray(r["x"]) - ref.x)) <= 1e-9, k
        every = run_cli("solve", "unicycle", "--graphs", "all", "--ic", "0:2")
        assert every.returncode == 0 and "/srv/solve" in every.stderr and "/srv2/solve" in every.stderr, every.stderr
        both = run_cli("solve", "unicycle", "--graph", "/srv", "--graphs", "all")
        assert both.returncode == 2 and "exclude each other" in both.stderr
        none = run_cli("solve", "linear2d", "--graphs", "all", "--graph-timeout", "3")
        assert none.returncode == 1 and "no graph serving linear2d" in none.stderr and "/srv (unicycle" in none.stderr
        # a graph killed mid-sweep: its starts go to the other, each answered once
        before = goals_completed(g2)
        sweep = processes.start([sys.executable, "-m", "lca_ros", "solve", "unicycle", "--graphs", "/srv,/srv2",
                                 "--ic", "0:40", "--json", "--set", "tol=1e-4"], env=node_env)
        goals_completed(g2, more_than=before + 1)  # two of the sweep's goals answered there
        os.killpg(g2.proc.pid, signal.SIGKILL)
        stdout, stderr = sweep.communicate(timeout=240)
        assert sweep.returncode == 0, stderr
        # (its nodes see their launcher gone and stop serving first: the goals it held come back, sent again)
        assert "graph /srv2 lost" in stderr or "graph /srv2 stopped serving" in stderr, stderr
        results = json.loads(stdout)["results"]
        assert len(results) == 40 and all(r["converged"] for r in results)
        _, ref = reference(39, tol=1e-4)
        assert np.max(np.abs(np.asarray(results[39]["x"]) - ref.x)) <= 1e-9
    finally:
        g2.close()
    # every graph lost mid-sweep: exit 1, the answered starts printed, the others named
    g3 = Serving(cli, wait_stderr, "/srv3", "unicycle")
    try:
        sweep = processes.start([sys.executable, "-m", "lca_ros", "solve", "unicycle", "--graphs", "/srv3",
                                 "--ic", "0:200", "--json", "--set", "tol=1e-4"], env=node_env)
        goals_completed(g3, more_than=1)
        os.killpg(g3.proc.pid, signal.SIGKILL)
        stdout, stderr = sweep.communicate(timeout=240)
        assert sweep.returncode == 1, stderr
        missing = json.loads(re.search(r"starts not answered: (\[.*\])", stderr).group(1))
        done = json.loads(stdout)
        assert missing and sorted(done["starts"] + missing) == list(range(200)), stderr
        for k, r in zip(done["starts"][:3], done["results"]):
            _, ref = reference(k, tol=1e-4)
            assert r["admm_iterations"] == ref.iterations, k
    finally:
        g3.close()


def test_a_foreign_writer_that_asserts_once_and_falls_silent_leaves_the_graph_serving(graph):
    """The false alarm of issue 29 under --serve: a foreign writer on /srv/alive/tracker asserts once
    (lease 1 s) and falls silent; the plant's confirmed-loss watch keeps serving and OK."""
    from lca_ros.graph.msgs import message_class
    from lca_ros.graph.qos import to_rclpy
    from lca_ros.graph.topics import alive_topic

    node = graph.client._node.rclpy_node
    topic = alive_topic("tracker")
    pub = node.create_publisher(message_class(topic.type), f"{graph.ns}/{topic.name}", to_rclpy(topic.writer, 1.0))
    status: dict = {}
    sub = node.create_subscription(message_class("diagnostic_msgs/msg/DiagnosticArray"), "/diagnostics",
                                   lambda m: status.update({s.name: s for s in m.status}), 10)
    try:
        t = time.monotonic()
        while time.monotonic() - t < 1.0:  # matched, then one assertion
            graph.client.spin(0.05)
        pub.assert_liveliness()
        t = time.monotonic()
        while time.monotonic() - t < 4.0:  # its lease (1 s) runs out; the plant's watch sees a lapse
            graph.client.spin(0.05)
        plant = status[f"{graph.ns}/plant"]
        values = {kv.key: kv.value for kv in plant.values}
        assert plant.level == b"\x00", plant.message
        assert values["serving"] == "yes" and not values[f"node {graph.ns}/tracker"].startswith("lost")
        a = answer_of(graph, 0)
        assert a.status == "succeeded" and a.stop_reason == "converged"
        log = next(ln.split(", log ")[1].strip() for ln in graph.lines if f"started {graph.ns}/plant " in ln)
        with open(log) as fh:  # the plant's watch saw the foreign writer, and said so once
            assert sum(f"a foreign writer on {graph.ns}/alive/tracker" in line for line in fh) == 1
    finally:
        node.destroy_publisher(pub)
        node.destroy_subscription(sub)
