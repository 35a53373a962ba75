"""colcon's (ament_python) build of lca_ros in a ROS 2 Jazzy workspace; pip uses ../../pyproject.toml.

`lca_ros` here is a link to the package at the repository root. `ros2 run lca_ros planner|tracker|dual|plant
SCENARIO [--ic N] [--set K=V] [--ros-args ...]` starts one node, `ros2 launch lca_ros lca.launch.py
scenario:=unicycle` all four. A plain install carries every runtime file the pip wheel carries: the Fast DDS
profile (package data) and the simulation data, the repository's sim/ copied to lca_ros/_sim/ (where
lca_ros/scenarios/data.py looks first); a --symlink-install reads sim/ from the clone instead.
"""

from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent
SIM = (HERE / ".." / ".." / "sim").resolve()


class build_py_with_sim(build_py):
    """build_py, plus ``sim/**/*.yaml`` as ``lca_ros/_sim/`` in the build tree (so in the install)."""

    def run(self):
        super().run()
        for f in sorted(SIM.rglob("*.yaml")):
            target = Path(self.build_lib) / "lca_ros" / "_sim" / f.relative_to(SIM)
            self.mkpath(str(target.parent))
            self.copy_file(str(f), str(target))


setup(
    name="lca_ros",
    version="0.1.0",
    packages=find_packages(include=["lca_ros", "lca_ros.*"]),
    package_data={"lca_ros.graph": ["fastdds.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/lca_ros"]),
        ("share/lca_ros", ["package.xml"]),
        ("share/lca_ros/launch", ["launch/lca.launch.py"]),
        ("share/lca_ros/config", ["config/params.yaml"]),
    ],
    cmdclass={"build_py": build_py_with_sim},
    zip_safe=False,
    extras_require={"test": ["pytest"]},  # `colcon test` runs test/ with pytest
    entry_points={"console_scripts": [
        "planner = lca_ros.cli:ros2_run_planner",
        "tracker = lca_ros.cli:ros2_run_tracker",
        "dual = lca_ros.cli:ros2_run_dual",
        "plant = lca_ros.cli:ros2_run_plant",
        "robot = lca_ros.cli:ros2_run_robot",
        "manager = lca_ros.cli:ros2_run_manager",
        "lca-ros = lca_ros.cli:main",
    ]},
)
