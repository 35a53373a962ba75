"""ros2 launch lca_ros lca.launch.py [scenario:=unicycle] [ic:=0] [seed:=0] [mpc:=false] [namespace:=/lca]
[params_file:=FILE] [set:='KEY=VALUE ...'] [log_level:=info] [serve:=false]

The same four processes as `lca-ros launch` (planner, tracker, dual, plant: `ros2 run lca_ros ROLE SCENARIO
--ic IC --seed SEED [--set KEY=VALUE ...]`), as launch_ros Nodes in `namespace`, each loading `params_file`
(sections per node: `/**/dual`, ...; config/params.yaml lists every parameter). The plant requests the
first solve once the solver nodes are ready, runs the closed loop, logs its summary ("closed loop done")
and exits (exit_when_done); its exit ends the launch. A node that fails (e.g. `scenario:=nope`: each node
exits 2) ends it too, through an OnProcessExit handler that raises with the node's last line, so that
`ros2 launch` exits 1 (launch does not forward a child's exit code). `lca-ros launch` adds the launcher's
collection of the answer (JSON, fault reports), which this file leaves out.

serve:=true: a serving graph instead. The four nodes are managed (`--serve`: rclpy LifecycleNodes) and a
fifth process, the lifecycle manager (`ros2 run lca_ros manager`, node `lifecycle_manager` in the namespace),
configures and activates them, as nav2's lifecycle_manager does; the plant then serves the Solve action
(`ros2 action send_goal NS/solve lca_msgs/action/Solve ...`) until Ctrl-C, and nothing exits by itself.
"""

import shlex

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnProcessIO
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from lca_ros.graph.topics import MANAGER, NAMESPACE, NODES

#: name, default, description of every argument
ARGUMENTS = (
    ("scenario", "unicycle", "scenario name (`lca-ros scenarios`), path/to/problem.yaml or module:function"),
    ("ic", "0", "index of the seeded initial state (0-based)"),
    ("seed", "0", "seed of the initial-state draw"),
    ("mpc", "false", "model predictive control in the plant (re-solves; mpc_mode etc. with set:=)"),
    ("namespace", NAMESPACE, "the graph's ROS namespace: every node, topic and service in it"),
    ("params_file", "", "a ROS parameters file every node loads (e.g. share/lca_ros/config/params.yaml)"),
    ("set", "", "--set values for every node, space-separated KEY=VALUE pairs (ADMM options, horizon, x0, goal, "
                "system and plant parameters), e.g. set:='tol=1e-3 noise_std=0.02'"),
    ("log_level", "info", "the nodes' log level (--log-level): debug, info, warn, error"),
    ("serve", "false", "a serving graph: managed nodes brought to active by a lifecycle manager, the plant serving "
                       "the Solve action until Ctrl-C (false: one problem, the launch ends with the plant)"),
)


def _set_pairs(text: str) -> list[str]:
    pairs = shlex.split(text)
    bad = [p for p in pairs if "=" not in p or p.startswith("=")]
    if bad:
        raise RuntimeError(f"set:={text!r}: expected space-separated KEY=VALUE pairs, got {bad}")
    return pairs


def _on_exit(role: str, last: dict):
    """A node's exit: a failure raises (the launch ends, exit 1, with the node's reason); the
    plant's clean exit (its closed loop is done) ends the launch."""

    def handle(event, context):
        if context.is_shutdown:
            return None
        if event.returncode != 0:
            raise RuntimeError(f"node {role} exited with code {event.returncode}: {last.get(role, '(no output)')}")
        why = "the plant finished its closed loop" if role == "plant" else f"node {role} exited"
        return [LogInfo(msg=why), EmitEvent(event=Shutdown(reason=why))]

    return handle


def _remember(role: str, last: dict):
    def handle(event):
        lines = [ln for ln in event.text.decode(errors="replace").splitlines() if ln.strip()]
        if lines:
            last[role] = lines[-1]

    return handle


def _graph(context):
    value = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    unknown = sorted(set(context.launch_configurations) - {name for name, _, _ in ARGUMENTS})
    actions = [LogInfo(msg=f"ignored launch argument(s) {', '.join(unknown)}: not arguments of lca.launch.py "
                           "(parameters: params_file:=FILE or set:='KEY=VALUE')")] if unknown else []
    argv = [value["scenario"], "--ic", value["ic"], "--seed", value["seed"]]
    for pair in _set_pairs(value["set"]):
        argv += ["--set", pair]
    files = [value["params_file"]] if value["params_file"] else []
    mpc = value["mpc"].lower() in ("true", "1", "yes")
    serve = value["serve"].lower() in ("true", "1", "yes")
    last: dict = {}
    for role in NODES:
        node = Node(package="lca_ros", executable=role, name=role, namespace=value["namespace"], output="screen",
                    arguments=argv + (["--mpc"] if role == "plant" and mpc else []) + (["--serve"] if serve else []),
                    parameters=files + ([{"exit_when_done": True}] if role == "plant" and not serve else []),
                    ros_arguments=["--log-level", value["log_level"]])
        actions += [node,
                    RegisterEventHandler(OnProcessIO(target_action=node, on_stderr=_remember(role, last))),
                    RegisterEventHandler(OnProcessExit(target_action=node, on_exit=_on_exit(role, last)))]
    if serve:
        manager = Node(package="lca_ros", executable="manager", name=MANAGER, namespace=value["namespace"],
                       output="screen", arguments=["--namespace", value["namespace"]])
        actions += [manager,
                    RegisterEventHandler(OnProcessIO(target_action=manager, on_stderr=_remember(MANAGER, last))),
                    RegisterEventHandler(OnProcessExit(target_action=manager, on_exit=_on_exit(MANAGER, last)))]
    return actions


def generate_launch_description():
    return LaunchDescription([*(DeclareLaunchArgument(name, default_value=default, description=doc)
                                for name, default, doc in ARGUMENTS),
                              OpaqueFunction(function=_graph)])
