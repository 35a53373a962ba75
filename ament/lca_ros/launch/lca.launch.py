"""ros2 launch lca_ros lca.launch.py scenario:=unicycle [ic:=0] [seed:=0] [mpc:=false]

The same four processes as `lca-ros launch` (planner, tracker, dual, plant; the same arguments),
as launch_ros Nodes. The plant requests the first solve once the three solver nodes are ready and
prints its closed-loop summary on /lca/plant/summary; `lca-ros launch` adds the launcher's own
collection of the answer (JSON), which this file leaves out.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition, UnlessCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    args = [DeclareLaunchArgument("scenario", default_value="unicycle"),
            DeclareLaunchArgument("ic", default_value="0"),
            DeclareLaunchArgument("seed", default_value="0"),
            DeclareLaunchArgument("mpc", default_value="false")]
    common = [LaunchConfiguration("scenario"), "--ic", LaunchConfiguration("ic"), "--seed", LaunchConfiguration("seed")]
    nodes = [Node(package="lca_ros", executable=name, arguments=common, output="screen")
             for name in ("planner", "tracker", "dual")]
    nodes += [Node(package="lca_ros", executable="plant", arguments=common, output="screen",
                   condition=UnlessCondition(LaunchConfiguration("mpc"))),
              Node(package="lca_ros", executable="plant", arguments=[*common, "--mpc"], output="screen",
                   condition=IfCondition(LaunchConfiguration("mpc")))]
    return LaunchDescription(args + nodes)
