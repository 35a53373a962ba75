"""The two ROS 2 workspace packages colcon builds from a clone in ``src/``: what can be checked without
colcon, launch_ros or ros2cli (none is on PyPI): the metadata parses, every entry point resolves."""

from __future__ import annotations

import ast
import importlib
import py_compile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

catkin_pkg = pytest.importorskip("catkin_pkg.package", reason="catkin_pkg (the test extras) parses package.xml")


@pytest.mark.parametrize("path, name, build_type", [("msgs_schema/lca_msgs", "lca_msgs", "ament_cmake"),
                                                    ("ament/lca_ros", "lca_ros", "ament_python")])
def test_package_xml_parses(path, name, build_type):
    pkg = catkin_pkg.parse_package(REPO / path / "package.xml")
    pkg.validate()
    assert pkg.name == name and pkg.get_build_type() == build_type


def test_interface_package_is_a_rosidl_package():
    pkg = catkin_pkg.parse_package(REPO / "msgs_schema/lca_msgs/package.xml")
    assert "rosidl_interface_packages" in {g.name for g in pkg.member_of_groups}
    msgs = sorted(p.name for p in (REPO / "msgs_schema/lca_msgs/msg").glob("*.msg"))
    cmake = (REPO / "msgs_schema/lca_msgs/CMakeLists.txt").read_text()
    assert msgs and all(f'"msg/{m}"' in cmake for m in msgs)


def _setup_kwargs() -> dict:
    tree = ast.parse((REPO / "ament/lca_ros/setup.py").read_text())
    call = next(n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup")
    return {kw.arg: ast.literal_eval(kw.value) for kw in call.keywords if kw.arg in ("name", "entry_points",
                                                                                    "data_files")}


def test_ros2_run_entry_points_resolve():
    kw = _setup_kwargs()
    assert kw["name"] == "lca_ros"
    scripts = dict(s.replace(" ", "").split("=") for s in kw["entry_points"]["console_scripts"])
    assert {"planner", "tracker", "dual", "plant", "manager"} <= set(scripts)
    for target in scripts.values():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func))


def test_ament_files_exist_and_the_package_links_to_the_sources():
    root = REPO / "ament/lca_ros"
    for _, files in _setup_kwargs()["data_files"]:
        for f in files:
            assert (root / f).exists(), f
    assert (root / "lca_ros" / "__init__.py").resolve() == (REPO / "lca_ros/__init__.py").resolve()
    py_compile.compile(str(root / "launch/lca.launch.py"), doraise=True)


def test_the_launch_file_starts_every_node_and_describes_every_argument():
    """Without launch_ros (not on PyPI): its ARGUMENTS table, read from the file, and the nodes it
    starts, the topic table's roles (ros2 launch itself: docs/ros2.md)."""
    tree = ast.parse((REPO / "ament/lca_ros/launch/lca.launch.py").read_text())
    table = next(n.value for n in tree.body if isinstance(n, ast.Assign) and n.targets[0].id == "ARGUMENTS")
    args = {ast.literal_eval(row.elts[0]): ast.literal_eval(row.elts[2]) for row in table.elts}  # name: description
    assert {"scenario", "ic", "seed", "mpc", "namespace", "params_file", "set", "serve"} <= set(args)
    assert all(args.values())
    imports = {a.name for n in tree.body if isinstance(n, ast.ImportFrom) and n.module == "lca_ros.graph.topics"
               for a in n.names}
    assert "NODES" in imports  # for role in NODES: one launch_ros Node each
