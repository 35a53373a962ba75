"""The ADMM layers as ROS 2 nodes, one process each (``lca-ros run NODE SCENARIO ...``).
They import core, the API (problems), the transport (:mod:`lca_ros.graph`) and viz (markers); never the CLI.

``/lca/planner`` (eq. 6a), ``/lca/tracker`` (eq. 6b), ``/lca/dual`` (eq. 6c) and the simulated
``/lca/plant``. Each class is thin: the constructor creates publishers, subscriptions and
timers; the callbacks parse a message, call :mod:`lca_ros.core` and publish. Every process
resolves the same :class:`~lca_ros.api.Spec` (``api.resolve`` is deterministic), so the nodes
agree on the problem. Protocol (solve ``s``, iteration ``k``)::

    plant   SolveRequest(s, x0, u_init)                       -> planner, tracker, dual
    dual    Dual(s, 0): v^0 = w^0 = 0, rho^0                  -> planner, tracker, plant
    planner Reference(s, k+1) from Dual(s, k) + Trajectory(s, k)
    tracker Trajectory(s, k)  from Reference(s, k) + Dual(s, k-1)
    dual    Dual(s, k)        from Reference(s, k) + Trajectory(s, k); converged / finished end it
"""

from __future__ import annotations

from . import common

NODES = ("planner", "tracker", "dual", "plant")


def node_class(name: str):
    if name == "planner":
        from .planner import PlannerNode as cls
    elif name == "tracker":
        from .tracker import TrackerNode as cls
    elif name == "dual":
        from .dual import DualNode as cls
    elif name == "plant":
        from .plant import PlantNode as cls
    else:
        raise ValueError(f"unknown node {name!r}; expected one of {list(NODES)}")
    return cls


def build_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
               params: dict | None = None):
    """Resolve the spec and construct node ``name``; returns ``(RosNode, node object)``.

    ``params`` (``--ros-args -p``) win over the ``--set`` values in ``overrides``.
    """
    from ..api.problems import resolve
    from ..api.spec import InputError
    from ..graph.node import RosNode

    cls = node_class(name)
    problem_overrides, graph_params = common.split_overrides(overrides)
    graph_params.update(params or {})
    spec = resolve(target, ic=ic, seed=seed, overrides=problem_overrides)
    node = RosNode(common.NODE_NAMES[name], parameter_overrides=graph_params)
    cache = common.ProblemCache(spec, target, ic, seed, problem_overrides, node.get_logger())
    try:
        obj = cls(spec, cache, node)
    except (ValueError, TypeError) as e:  # the node's parameters are what the user gave
        from ..core.planner import InfeasiblePlanError

        node.shutdown()
        if isinstance(e, InfeasiblePlanError):
            raise
        raise InputError(f"{common.NODE_NAMES[name]}: {e}") from None
    common.start_heartbeat(node)
    return node, obj


def run_node(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
             params: dict | None = None) -> int:
    """Build node ``name`` and spin it until SIGTERM/SIGINT (or the launcher exits)."""
    import os

    from ..core.planner import InfeasiblePlanError
    from ..graph.node import shutdown as rclpy_shutdown

    node, _ = build_node(name, target, ic, seed, overrides, params)
    flag = common.install_shutdown(node, watch_parent=bool(os.environ.get("LCA_ROS_WATCH_PARENT")))
    node.get_logger().info(f"started ({target}, ic {ic}, seed {seed}, pid {os.getpid()})")
    try:
        common.spin_until(node, flag)
    except InfeasiblePlanError as e:
        node.get_logger().error(f"infeasible planning problem: {e}")
        return 2
    finally:
        node.shutdown()
        rclpy_shutdown()
    return 0


__all__ = ["NODES", "node_class", "build_node", "run_node", "common"]
