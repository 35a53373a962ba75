"""The colcon workspace a ROS 2 user builds (the session's ``colcon_install``: ``colcon build`` of the
two packages, plain install, no CMake arguments, colcon from PyPI on this environment's ros-jazzy-*
wheels): the install carries every runtime file, and its Python imports the install, not this clone.
A graph solve from that install (its ``lib/lca_ros/lca-ros``, what ``ros2 run lca_ros lca-ros`` runs,
and the four nodes it starts) is ``tests/nodes/test_namespaces.py``'s first graph.

Skipped, with the reason, where this Python has no colcon or no rosidl generators (``pip install -e
'.[test]'`` brings both).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.graph, pytest.mark.timeout(900)]


def test_a_plain_colcon_build_installs_what_the_nodes_run(colcon_install, tmp_path):
    if colcon_install.missing:
        pytest.skip(colcon_install.missing)
    install = colcon_install.install
    site = next((install / "lca_ros" / "lib").glob("python*/site-packages"))
    assert not (site / "lca_ros").is_symlink()  # a plain install: copies, not links into the clone
    assert (site / "lca_ros" / "_sim" / "scenarios" / "linear2d.yaml").is_file()
    assert (site / "lca_ros" / "_sim" / "plant.yaml").is_file()
    assert (site / "lca_ros" / "graph" / "fastdds.xml").is_file()
    share = install / "lca_ros" / "share" / "lca_ros"
    assert (share / "config" / "params.yaml").is_file() and (share / "launch" / "lca.launch.py").is_file()
    code = ("import lca_ros, lca_msgs.msg, lca_ros.scenarios.data as d, lca_ros.graph.env as e\n"
            "print(lca_ros.__file__); print(lca_msgs.__file__); print(d.sim_dir())\n"
            "print(e.ros_environment({})['FASTRTPS_DEFAULT_PROFILES_FILE'])")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=colcon_install.env(), capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    paths = [Path(p) for p in out.stdout.split()]
    assert len(paths) == 4 and all(p.is_relative_to(install) for p in paths), out.stdout
