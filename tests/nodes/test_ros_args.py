"""Every ``--ros-args`` as rcl defines it, on a real node process: params files (``/**`` and per-node
sections), ``-p``, remaps (``__ns``, ``__node``, a topic), ``--log-level``; an int for a double at start
and at run time; ``lca-ros param dump`` in ros2's format, read back by rcl unchanged; a re-solve warm
started after a run-time ``rho`` keeps the unscaled duals."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import rclpy
import yaml
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient

from lca_ros import api
from lca_ros.cli import main
from lca_ros.graph import params
from lca_ros.graph.node import RosNode
from lca_ros.nodes import protocol as c
from lca_ros.nodes.dual import DualNode
from lca_ros.nodes.solver import ProblemCache

pytestmark = [pytest.mark.graph, pytest.mark.timeout(300)]


def test_ros_args_reach_rcl(processes, node_env, wait_stderr, tmp_path, capfd):
    """A dual node under ``-r __ns:=/r1 -r __node:=dual2 -r dual:=dual_out``, a params file whose ``/**``
    section sets ``rho: 3`` (an int) and ``tol`` and whose ``/**/dual2`` section sets ``max_iters``, a
    ``-p`` after it, ``--log-level debug``."""
    pfile = tmp_path / "p.yaml"
    pfile.write_text("/**:\n  ros__parameters:\n    rho: 3\n    tol: 0.02\n    stall_iters: 9\n"
                     "/**/dual2:\n  ros__parameters:\n    max_iters: 55\n/**/dual:\n  ros__parameters:\n"
                     "    max_iters: 66\n")
    proc = processes.start([sys.executable, "-m", "lca_ros", "run", "dual", "linear2d", "--ros-args", "--params-file",
                            str(pfile), "-p", "stall_iters:=7", "-r", "__ns:=/r1", "-r", "__node:=dual2", "-r",
                            "dual:=dual_out", "--log-level", "debug"], env=node_env)
    lines: list[str] = []
    wait_stderr(proc, r"\[r1\.dual2\]: started", lines=lines)
    assert any("[DEBUG]" in line for line in lines), "".join(lines)
    name = "/r1/dual2"
    got = {k: params.param_get(name, k) for k in ("rho", "tol", "max_iters", "stall_iters")}
    assert got == {"rho": 3.0, "tol": 0.02, "max_iters": 55, "stall_iters": 7}  # the later -p wins
    tool = RosNode("/_test_ros_args")
    try:
        g = tool.rclpy_node
        def writers():
            return [(w.node_namespace, w.node_name) for w in g.get_publishers_info_by_topic("/r1/dual_out")]

        # a writer can be discovered before its node's name (rmw's discovery info): "_NODE_NAME_UNKNOWN_" till then
        deadline = 30
        while deadline > 0 and (not writers() or any("_UNKNOWN_" in n for _, n in writers())):
            tool.spin_once(0.1)
            deadline -= 0.1
        assert writers() == [("/r1", "dual2")]
        assert not g.get_publishers_info_by_topic("/r1/dual") and not g.get_publishers_info_by_topic("/lca/dual")

        # an INTEGER sent for a double parameter, as `ros2 param set /r1/dual2 rho 10` sends it
        client = AsyncParameterClient(g, name)
        assert client.wait_for_services(timeout_sec=10)
        future = client.set_parameters([Parameter("rho", Parameter.Type.INTEGER, 10)])
        while not future.done():
            tool.spin_once(0.05)
        assert future.result().results[0].successful, future.result().results[0].reason
        assert params.param_get(name, "rho") == 10.0
    finally:
        tool.shutdown()

    assert main(["param", "dump", name]) == 0  # lca-ros param dump, in this process
    dump = capfd.readouterr().out
    values = yaml.safe_load(dump)[name]["ros__parameters"]
    assert dump.endswith("\n\n") and list(values) == sorted(values)  # as ros2 param dump prints it
    assert values["rho"] == 10.0 and values["max_iters"] == 55 and "use_sim_time" in values
    # the dump loads back unchanged: rcl's own parse of it, for a node of that name
    (tmp_path / "dump.yaml").write_text(dump)
    ctx = rclpy.Context()
    rclpy.init(args=["x", "--ros-args", "--params-file", str(tmp_path / "dump.yaml")], context=ctx)
    try:
        node = rclpy.create_node("dual2", namespace="/r1", context=ctx, start_parameter_services=False)
        loaded = {k: p.value for k, p in node._parameter_overrides.items()}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert loaded == values


def test_a_params_file_value_its_descriptor_refuses_exits_2(run_cli, tmp_path):
    """(The same check as ``-p``'s, tests/nodes/test_rclpy.py: the value rcl resolved for the node.)"""
    pfile = tmp_path / "bad.yaml"
    pfile.write_text("/**:\n  ros__parameters:\n    max_iters: 2.5\n")
    out = run_cli("run", "dual", "linear2d", "--ros-args", "--params-file", str(pfile))
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "lca-ros: error: /lca/dual: parameter 'max_iters': expected int (max_iters must be an integer >= 1, got 2.5)"]


class _Pub:
    def __init__(self):
        self.sent = []

    def publish(self, msg):
        self.sent.append(msg)

    def get_subscription_count(self):
        return 0


class _Sub:
    def get_publisher_count(self):
        return 0


class _Node:
    """What DualNode asks of its RosNode, without DDS: parameters one can set, publishers that keep."""

    namespace, full_name = "/lca", "/lca/dual"

    def __init__(self):
        self.params = {}

    def override(self, name, default):
        return default

    def declare_parameter(self, name, default, *_):
        self.params[name] = default
        return default

    def get_parameter(self, name):
        return self.params[name]

    def add_validator(self, check):
        pass

    def publisher(self, topic):
        return _Pub()

    def subscription(self, topic, callback):
        return _Sub()

    def create_timer(self, *_):
        return None

    def get_logger(self):
        return None


def test_a_rho_set_at_run_time_starts_the_next_warm_re_solve_with_the_same_unscaled_duals():
    spec = api.resolve("unicycle", 0, 0)
    node = _Node()
    dual = DualNode(spec, ProblemCache(spec, "unicycle", 0, 0, {}, None), node)
    p = spec.problem
    dual.on_request(c.request_msg(1, p.x0, p.m))
    assert dual.layer.rho == spec.options.rho
    v = np.random.default_rng(0).normal(size=dual.layer.v.shape)
    dual.layer.state = dual.layer.state._replace(v=v, rho=0.8)  # where solve 1 ended (rho adapted)
    dual.solve.active = False

    dual.on_request(c.request_msg(2, p.x0, p.m, warm_shift=0))  # rho unchanged: the re-solve keeps rho 0.8
    assert dual.layer.rho == 0.8 and np.array_equal(dual.layer.v, v)
    dual.solve.active = False

    node.params["rho"] = 2.0  # `param set /lca/dual rho 2`
    dual.on_request(c.request_msg(3, p.x0, p.m, warm_shift=0))
    assert dual.layer.rho == 2.0
    np.testing.assert_allclose(2.0 * dual.layer.v, 0.8 * v, rtol=1e-15)  # y = rho v kept
    assert node.params["rho"] == 2.0
