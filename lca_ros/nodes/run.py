"""Build one node of the graph and spin it (``lca-ros run NODE ...``, ``ros2 run lca_ros NODE ...``).

One-shot (the default) the node is built at once and runs. Managed (``--serve``) it is an rclpy
``LifecycleNode`` (:class:`ManagedNode`): ``configure`` builds the layer (its problem, its compiled
code) and then starts its liveliness, ``activate`` serves, ``deactivate`` stops serving (the layer
ends its solve; the plant aborts its goals), ``cleanup`` destroys what ``configure`` created,
``shutdown`` ends the process (exit 0). Either way the node publishes its health on ``/diagnostics``.
"""

from __future__ import annotations

import os
import time

from ..api.problems import resolve
from ..api.spec import InputError, split_overrides
from ..core.planner import InfeasiblePlanError
from ..graph.auth import key_from_env
from ..graph.diagnostics import Diagnostics
from ..graph.node import TRANSITIONS, RosNode, init
from ..graph.node import shutdown as rclpy_shutdown
from ..graph.stderr_limit import limit_stderr
from ..graph.topics import NODES, ROBOT, node_name
from .health import node_health
from .process import ignore_late_interrupts, install_shutdown, spin_until, start_liveness
from .solver import ProblemCache

__all__ = ["NODES", "ManagedNode", "build_node", "node_class", "run_node"]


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


class ManagedNode:
    """Node ``role`` under lifecycle management (see the module docstring): ``construct()`` builds
    its layer object at ``configure``; ``obj`` is None while unconfigured. ``stop`` (a
    :class:`~.process.StopFlag`) ends the process at ``shutdown``."""

    def __init__(self, node: RosNode, role: str, construct) -> None:
        self.node, self.role, self.construct = node, role, construct
        self.obj = self.watch = self.stop = None
        self._before: set[int] = set()
        for transition in TRANSITIONS:
            node.on_transition(transition, getattr(self, transition))
        self.diagnostics = Diagnostics(node, lambda: node_health(node, self.obj, self.watch))

    def configure(self) -> str | None:
        self._before = self.node.entities()
        try:
            self.obj = self.construct()
        except InputError as e:
            return str(e)
        self.watch = self.obj.watch  # started once compiled: the lease runs from here
        self.node.get_logger().info("configured")
        return None

    def _serve(self, serving: bool) -> None:
        server = getattr(self.obj, "server", None)
        if server is not None:
            server.set_active(serving)
        elif hasattr(self.obj, "set_serving"):
            self.obj.set_serving(serving)

    def activate(self) -> str | None:
        self._serve(True)
        self.node.get_logger().info("active")
        return None

    def deactivate(self) -> str | None:
        self._serve(False)
        self.node.get_logger().info("inactive")
        return None

    def cleanup(self) -> str | None:
        self.node.destroy_since(self._before)
        self.obj = self.watch = None
        self.node.get_logger().info("cleaned up")
        return None

    def shutdown(self) -> str | None:
        if self.obj is not None:
            self._serve(False)
            self.on_exit()
        if self.stop is not None:
            self.stop.set()
        return None

    def on_exit(self) -> None:
        on_exit = getattr(self.obj, "on_exit", None)
        if on_exit is not None:
            on_exit()

    def wind_down(self, seconds: float = 0.5) -> None:
        """SIGINT or SIGTERM while active (a ``ros2 launch`` Ctrl-C reaches every node at once, before
        any manager can deactivate it): stop serving first (the plant aborts its goals, ``inactive``,
        and their results go out while the node spins ``seconds`` more; a robot stands), then exit."""
        if self.obj is None or self.node.lifecycle_state != "active":
            return
        self.node.get_logger().info("stopping while active: serving no more")
        self._serve(False)
        end = time.monotonic() + seconds
        while time.monotonic() < end and not self.node.is_shutdown:
            self.node.spin_once(0.05)


def build_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
               ros_args: list[str] | None = None, serve: bool = False):
    """Resolve the spec and construct node ``name``; returns ``(RosNode, node object)`` (serving: a
    :class:`ManagedNode`, whose ``configure`` constructs it).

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
    serve = bool(serve) and name in NODES  # (the stand-in robot is not a node of the graph)
    node = RosNode(node_name(name), parameter_overrides=ov.node, key=key, managed=serve)
    cache = ProblemCache(spec, target, ic, seed, ov.problem, node.get_logger())

    def construct():
        try:
            obj = cls(spec, cache, node, serve=True) if name == "plant" and serve else cls(spec, cache, node)
            if serve and hasattr(obj, "set_serving"):  # a layer node serves once active
                obj.set_serving(False)
        except (ValueError, TypeError) as e:  # the node's parameters are what the user gave
            if isinstance(e, InfeasiblePlanError):
                raise
            raise InputError(f"{node.full_name}: {e}") from None
        unused = node.unused_overrides()
        if unused:
            node.get_logger().warn(f"parameter override(s) {', '.join(unused)}: not parameters of this node "
                                   "(ignored)")
        if name in NODES:
            obj.watch = start_liveness(node, name, float(node.get_parameter("node_timeout")),
                                       getattr(obj, "on_liveness", None))
        return obj

    if serve:
        return node, ManagedNode(node, name, construct)
    try:
        obj = construct()
    except (InputError, InfeasiblePlanError):
        node.shutdown()
        raise
    if name in NODES:
        obj.diagnostics = Diagnostics(node, lambda: node_health(node, obj, obj.watch))
    return node, obj


def run_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
             ros_args: list[str] | None = None, serve: bool = False) -> int:
    """Build node ``name`` and spin it until SIGTERM/SIGINT (or the launcher exits; serving, also
    its ``shutdown`` transition)."""
    node, obj = build_node(name, target, ic, seed, overrides, ros_args, serve)
    limit_stderr()  # what rcutils and Fast DDS print under a flood of bad samples, bounded too
    flag = install_shutdown(node, watch_parent=bool(os.environ.get("LCA_ROS_WATCH_PARENT")))
    if isinstance(obj, ManagedNode):
        obj.stop = flag
    elif hasattr(obj, "stop_flag"):  # a node that ends itself (the stand-in robot on a non-finite state)
        obj.stop_flag = flag
    node.get_logger().info(f"started ({target}, ic {ic}, seed {seed}, pid {os.getpid()}"
                           f"{', managed: unconfigured' if isinstance(obj, ManagedNode) else ''})")
    try:
        spin_until(node, flag)
        if isinstance(obj, ManagedNode):
            obj.wind_down()
    except InfeasiblePlanError as e:
        node.get_logger().error(f"infeasible planning problem: {e}")
        return 2
    finally:
        on_exit = getattr(obj, "on_exit", None)  # e.g. a zero Twist to the robot, before the node goes
        if on_exit is not None and not node.is_shutdown:
            on_exit()
        node.shutdown()
        rclpy_shutdown()
        ignore_late_interrupts()
    return int(getattr(obj, "exit_code", 0) or 0)
