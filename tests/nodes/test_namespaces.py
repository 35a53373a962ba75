"""Two graphs in one ROS domain under two namespaces (``lca-ros launch --namespace``), with different
scenarios and one graph id, each solve their own problem: the namespaces alone keep them apart. The
first graph runs from a plain colcon install (``lib/lca_ros/lca-ros``, the session's
``colcon_install``) where this environment has colcon, from this clone otherwise."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from answers import assert_same_answer

from lca_ros import api

pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]


def _reference(target, overrides=None):
    spec = api.resolve(target, 0, 0, {**(overrides or {}), "fused": False})
    return api.summary(spec, api.solve(spec))


def test_two_graphs_under_two_namespaces_solve_their_own_problems(colcon_install, tmp_path, node_env):
    pfile = tmp_path / "g1.yaml"  # graph /g1 only: its dual's tol from a params file
    pfile.write_text("/**/dual:\n  ros__parameters:\n    tol: 0.001\n")
    source = ([sys.executable, "-m", "lca_ros"], node_env)
    installed = source if colcon_install.missing else ([colcon_install.executable("lca-ros")], colcon_install.env())
    runs = {"/g1": (installed, "linear2d", ["--params-file", str(pfile)]), "/g2": (source, "unicycle", [])}
    procs = {}
    for ns, ((argv, env), target, extra) in runs.items():
        procs[ns] = subprocess.Popen([*argv, "launch", target, "--namespace", ns, "--set", "graph_id=7", "--json",
                                      "--quiet", "--log-dir", str(tmp_path / ns.strip("/")), *extra], cwd=tmp_path,
                                     env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                     start_new_session=True)
    out = {}
    for ns, proc in procs.items():
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr[-3000:]
        out[ns] = json.loads(stdout)
    assert_same_answer(out["/g1"], _reference("linear2d", {"tol": 1e-3}))
    assert_same_answer(out["/g2"], _reference("unicycle"))
    for ns, (_, target, _) in runs.items():
        assert out[ns]["scenario"] == target and out[ns]["closed_loop"]["success"]
        assert list(out[ns]["graph"]["solves"]) == ["1"]  # its own plant's one request, no other graph's
        assert f"[{ns.strip('/')}.dual]: started" in (tmp_path / ns.strip("/") / "dual.log").read_text()
