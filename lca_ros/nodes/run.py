"""Build one node of the graph and spin it (``lca-ros run NODE ...``, ``ros2 run lca_ros NODE ...``)."""

from __future__ import annotations

import os

from ..api.problems import resolve
from ..api.spec import InputError, split_overrides
from ..core.planner import InfeasiblePlanError
from ..graph.auth import key_from_env
from ..graph.node import RosNode, init
from ..graph.node import shutdown as rclpy_shutdown
from ..graph.stderr_limit import limit_stderr
from ..graph.topics import NODES, ROBOT, node_name
from .process import install_shutdown, spin_until, start_liveness
from .solver import ProblemCache

__all__ = ["NODES", "build_node", "node_class", "run_node"]


def node_class(name: str):
    """The node class of role ``name`` (imported on use: each process loads only its layer)."""
    if name == "planner":
        from .planner import PlannerNode as cls  # noqa: PLC0415  (one layer's code per process)
    elif name == "tracker":
        from .tracker import TrackerNode as cls  # noqa: PLC0415  (one layer per process)
    elif name == "dual":
        from .dual import DualNode as cls  # noqa: PLC0415  (one layer per process)
    elif name == "plant":
        from .plant import PlantNode as cls  # noqa: PLC0415  (one layer per process)
    elif name == ROBOT:
        from .robot import RobotNode as cls  # noqa: PLC0415  (one layer per process)
    else:
        raise ValueError(f"unknown node {name!r}; expected one of {[*NODES, ROBOT]}")
    return cls


def build_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
               ros_args: list[str] | None = None):
    """Resolve the spec and construct node ``name``; returns ``(RosNode, node object)``.

    ``ros_args`` (``["--ros-args", ...]``) go to rcl (:func:`lca_ros.graph.node.init`): its
    parameter overrides (``-p``, ``--params-file``) win over the ``--set`` values in ``overrides``;
    a value a parameter refuses is an InputError before the node creates anything of its own. The
    message key is the file's that ``LCA_ROS_KEY_FILE`` names (none: the node runs
    unauthenticated, and says so).
    """
    cls = node_class(name)
    try:
        init(ros_args)
    except ValueError as e:
        raise InputError(str(e)) from None
    ov = split_overrides(overrides)
    spec = resolve(target, ic=ic, seed=seed, overrides=ov.problem)
    try:
        key = key_from_env()
    except ValueError as e:
        raise InputError(str(e)) from None
    node = RosNode(node_name(name), parameter_overrides=ov.node, key=key)
    cache = ProblemCache(spec, target, ic, seed, ov.problem, node.get_logger())
    try:
        obj = cls(spec, cache, node)
    except (ValueError, TypeError) as e:  # the node's parameters are what the user gave
        who = node.full_name
        node.shutdown()
        if isinstance(e, InfeasiblePlanError):
            raise
        raise InputError(f"{who}: {e}") from None
    unused = node.unused_overrides()
    if unused:
        node.get_logger().warn(f"parameter override(s) {', '.join(unused)}: not parameters of this node (ignored)")
    if name in NODES:  # (the stand-in robot is not a node of the graph)
        obj.watch = start_liveness(node, name, float(node.get_parameter("node_timeout")),
                                   getattr(obj, "on_liveness", None))
    return node, obj


def run_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
             ros_args: list[str] | None = None) -> int:
    """Build node ``name`` and spin it until SIGTERM/SIGINT (or the launcher exits)."""
    node, obj = build_node(name, target, ic, seed, overrides, ros_args)
    limit_stderr()  # what rcutils and Fast DDS print under a flood of bad samples, bounded too
    flag = install_shutdown(node, watch_parent=bool(os.environ.get("LCA_ROS_WATCH_PARENT")))
    node.get_logger().info(f"started ({target}, ic {ic}, seed {seed}, pid {os.getpid()})")
    try:
        spin_until(node, flag)
    except InfeasiblePlanError as e:
        node.get_logger().error(f"infeasible planning problem: {e}")
        return 2
    finally:
        on_exit = getattr(obj, "on_exit", None)  # e.g. a zero Twist to the robot, before the node goes
        if on_exit is not None and not node.is_shutdown:
            on_exit()
        node.shutdown()
        rclpy_shutdown()
    return 0
