"""A serving graph: ``lca-ros launch SCENARIO --serve`` starts the four nodes managed, brings them
to active and keeps them up, solving whatever the plant's ``Solve`` action is sent, until SIGINT
or SIGTERM.

The same preflight, key and node processes as a one-shot :func:`~.launcher.launch`; the launcher
is the lifecycle manager (:class:`~.manager.LifecycleManager`: configure every node, then activate
them) and watches each node's liveliness (a lost node is logged: the plant's diagnostics and its
goals say it, and it may come back). A node process that exits ends the launch (exit 1, naming
it). On SIGINT or SIGTERM the nodes are deactivated (the executing goal is aborted; a robot gets a
zero Twist) and shut down, every process group is stopped, and :func:`serve` returns 0.
"""

from __future__ import annotations

import os
import time

from ..graph.liveliness import Watch, watched_by
from ..graph.node import RosNode
from ..graph.topics import LAUNCHER, MANAGER, NAMESPACE, NODES, node_name
from .launcher import DEFAULT_STARTUP_TIMEOUT, GraphError, _message_key, _signals, _start_nodes, preflight
from .manager import LifecycleError, LifecycleManager
from .processes import NodeProcesses

__all__ = ["manage", "serve"]


def serve(target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None, mpc: bool = False,
          startup_timeout: float = DEFAULT_STARTUP_TIMEOUT, log_dir: str | os.PathLike | None = None,
          verbose: bool = True, on_ready=None, nodes=NODES, namespace: str = NAMESPACE, params_file=None,
          ros_args=(), timeout: float | None = None) -> int:
    """Serve ``target`` (its nodes' settings as :func:`~.launcher.launch`'s) until SIGINT/SIGTERM
    (or ``timeout`` s after it is up, then as a SIGTERM); returns 0 then.

    ``on_ready({name: pid})`` once every node is active. Raises InputError (bad input, before
    anything starts) and GraphError (a node that died, or failed or missed a transition at start-up).
    """
    t_enter = time.monotonic()
    plan = preflight(target, ic, seed, overrides, mpc, nodes, log_dir, None, namespace, params_file, ros_args)
    plan.serve = True
    with _signals() as stop, _message_key(plan) as key, \
            NodeProcesses(plan.log_dir, plan.env, namespace=plan.namespace) as procs:
        node = RosNode(node_name(LAUNCHER, plan.namespace), key=key)
        log = node.get_logger()
        names = {role: node_name(role, plan.namespace) for role in NODES}

        def died() -> None:
            gone = procs.died()
            if gone is not None:
                name, rc = gone
                raise GraphError(f"node {names[name]} exited (exit code {rc}); last lines of its log:\n"
                                 f"{procs.tail(name)}", node=names[name], code=2 if rc == 2 else 1)

        def check() -> None:
            stop.check()
            died()

        manager = None
        try:
            def said(name: str, lost: bool, why: str) -> None:  # (one call site per severity: rclpy's rule)
                if lost:
                    log.error(f"node {name} lost: {why}")
                else:
                    log.info(f"node {name} {why}")

            watch = Watch(node, watched_by(LAUNCHER), plan.graph.node_timeout, said)
            node.watch = watch  # (kept: its readers' event callbacks live as long as the node)
            _start_nodes(plan, procs, log, verbose)
            manager = LifecycleManager(node, names.values(), node.spin_once, check)
            try:
                manager.bring_up(startup_timeout)
            except LifecycleError as e:
                raise GraphError(f"start-up: {e}", node=e.node) from None
            up = time.monotonic()
            if verbose:
                log.info(f"serving {target} after {up - t_enter:.1f} s: Solve goals to "
                         f"{plan.namespace.rstrip('/')}/solve (lca-ros solve {target} --graph {plan.namespace}); "
                         f"logs in {plan.log_dir}")
            if on_ready is not None:
                on_ready(procs.pids())
            _hold(node, check, timeout)
        except KeyboardInterrupt:
            if verbose:
                log.info("stopping: deactivating and shutting down the nodes")
        finally:
            if manager is not None and procs.died() is None:
                manager.check = died
                manager.bring_down(3.0)
            node.shutdown()
    return 0


def _hold(node, check, timeout: float | None) -> None:
    """Spin ``node`` until ``check()`` raises (a signal: KeyboardInterrupt) or ``timeout`` s pass."""
    up = time.monotonic()
    while timeout is None or time.monotonic() - up < timeout:
        node.spin_once(0.1)
        check()


def manage(namespace: str = NAMESPACE, startup_timeout: float = DEFAULT_STARTUP_TIMEOUT,
           timeout: float | None = None, ros_args=()) -> int:
    """``lca-ros manage`` (``ros2 run lca_ros manager``; the launch file's ``serve:=true``): bring the
    managed nodes of the graph in ``namespace`` to active, hold them there until SIGINT/SIGTERM
    (or ``timeout``), then deactivate and shut them down; 0. GraphError for a node that fails or
    misses a transition at start-up (the nodes are someone else's processes: it starts none).
    ``ros_args``: its own node's ROS arguments (launch_ros gives every process ``-r __node:=``, ``-r __ns:=``)."""
    from ..graph.auth import key_from_env  # noqa: PLC0415  (the graph's key, where the nodes have one)
    from ..graph.node import check_namespace, init  # noqa: PLC0415  (as launch checks it)

    check_namespace(namespace)
    init(list(ros_args))
    with _signals() as stop:
        node = RosNode(node_name(MANAGER, namespace), key=key_from_env())
        log = node.get_logger()
        manager = LifecycleManager(node, [node_name(r, namespace) for r in NODES], node.spin_once, stop.check)
        try:
            manager.bring_up(startup_timeout)
            log.info(f"every node of {namespace} is active: serving {namespace.rstrip('/')}/solve")
            _hold(node, stop.check, timeout)
        except LifecycleError as e:
            raise GraphError(f"start-up: {e}", node=e.node) from None
        except KeyboardInterrupt:
            log.info("stopping: deactivating and shutting down the nodes")
        finally:  # (under ros2 launch the nodes got the same SIGINT and deactivate themselves: short waits)
            manager.check = lambda: None
            manager.bring_down(1.5)
            node.shutdown()
    return 0

