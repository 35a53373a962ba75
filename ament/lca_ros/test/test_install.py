"""`colcon test --packages-select lca_ros`: the installed package (a plain or a symlink install) runs.

Each check runs the executables colcon installed (``lib/lca_ros/``), in a scratch directory, with the
environment ``colcon test`` gives (the workspace's install spaces first), so they import the install,
not this source tree.
"""

import os
import subprocess
from pathlib import Path

import pytest

ament_index = pytest.importorskip("ament_index_python.packages", reason="ament_index_python (a ROS install)")
try:
    PREFIX = Path(ament_index.get_package_prefix("lca_ros"))
except ament_index.PackageNotFoundError:
    pytest.skip("lca_ros is not installed in a ROS workspace (colcon build, then colcon test)", allow_module_level=True)
BIN = PREFIX / "lib" / "lca_ros"
SHARE = PREFIX / "share" / "lca_ros"


def _run(tmp_path, *argv, timeout=120):
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.run([str(BIN / argv[0]), *argv[1:]], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.parametrize("executable", ["planner", "tracker", "dual", "plant", "lca-ros"])
def test_every_executable_starts(tmp_path, executable):
    out = _run(tmp_path, executable, "--help")
    assert out.returncode == 0, out.stderr
    assert "usage: lca-ros" in out.stdout


def test_the_simulation_data_and_the_fast_dds_profile_come_with_the_install(tmp_path):
    code = ("import lca_ros.scenarios.data as d, lca_ros.graph.env as e\n"
            "print(d.sim_dir()); print(e.ros_environment({})['FASTRTPS_DEFAULT_PROFILES_FILE'])")
    out = subprocess.run([str(BIN / "lca-ros"), "--help"], cwd=tmp_path, capture_output=True, text=True)
    python = (BIN / "lca-ros").read_text().splitlines()[0].removeprefix("#!").strip()  # the install's Python
    out = subprocess.run([python, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    sim, profile = (Path(line) for line in out.stdout.split())
    if not (SHARE / "package.xml").is_symlink():  # a plain install: its own copies, not the clone's
        assert sim.is_relative_to(PREFIX) and profile.is_relative_to(PREFIX), (sim, profile)
    assert (sim / "scenarios" / "unicycle.yaml").is_file() and (sim / "plant.yaml").is_file()
    assert profile.is_file() and "<profiles" in profile.read_text()
    scenarios = _run(tmp_path, "lca-ros", "scenarios")
    assert scenarios.returncode == 0 and "unicycle" in scenarios.stdout, scenarios.stderr


def test_the_installed_params_file_is_the_declared_one(tmp_path):
    assert (SHARE / "launch" / "lca.launch.py").is_file()
    out = _run(tmp_path, "lca-ros", "docs", "params", "--check", str(SHARE / "config" / "params.yaml"))
    assert out.returncode == 0, out.stderr


def test_a_params_file_value_out_of_range_stops_the_node_with_one_line(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/dual:\n  ros__parameters:\n    rho: -1.0\n")
    out = _run(tmp_path, "dual", "linear2d", "--ros-args", "--params-file", str(bad))
    assert out.returncode == 2 and out.stderr.strip().splitlines() == [
        "lca-ros: error: /lca/dual: parameter 'rho': out of range (rho must be positive and finite, got -1)"]
