"""colcon's (ament_python) build of lca_ros in a ROS 2 Jazzy workspace; pip uses ../../pyproject.toml.

`lca_ros` here is a link to the package at the repository root. `ros2 run lca_ros planner|tracker|dual|plant
SCENARIO [--ic N] [--set K=V] [--ros-args -p NAME:=VALUE]` starts one node, `ros2 launch lca_ros
lca.launch.py scenario:=unicycle` all four.
"""

from setuptools import find_packages, setup

setup(
    name="lca_ros",
    version="0.1.0",
    packages=find_packages(include=["lca_ros", "lca_ros.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/lca_ros"]),
        ("share/lca_ros", ["package.xml"]),
        ("share/lca_ros/launch", ["launch/lca.launch.py"]),
    ],
    zip_safe=False,
    entry_points={"console_scripts": [
        "planner = lca_ros.cli:ros2_run_planner",
        "tracker = lca_ros.cli:ros2_run_tracker",
        "dual = lca_ros.cli:ros2_run_dual",
        "plant = lca_ros.cli:ros2_run_plant",
        "lca-ros = lca_ros.cli:main",
    ]},
)
