"""The graph commands of ``lca-ros``: ``run``, ``launch`` (``--serve``), ``graphs``, ``manage``,
``topic list|echo|hz``, ``node list|info``, ``param list|get|set|dump``.

Exit codes as ``lca-ros solve``: 0 converged, 3 not converged, 2 bad input, 1 a node failed.
"""

from __future__ import annotations

import sys

from ..graph.stderr_limit import limit_stderr
from .common import (
    CliError,
    add_problem_args,
    emit_summary,
    new_bag_dir,
    nonnegative_seconds,
    parse_set,
    positive_count,
    positive_seconds,
)

__all__ = ["MPC_MODES", "add_commands", "add_mpc_mode", "check_graph_input", "cmd_graphs", "cmd_launch",
           "cmd_manage", "cmd_node", "cmd_param", "cmd_run", "cmd_serve", "cmd_topic", "foxglove_options",
           "with_mpc_mode"]


MPC_MODES = ("shrinking", "receding")


def with_mpc_mode(overrides: dict, mode: str | None) -> dict:
    """``--mpc-mode`` as the plant's ``mpc_mode`` parameter (it wins over ``--set mpc_mode=``)."""
    return overrides if mode is None else {**overrides, "mpc_mode": mode}


def add_mpc_mode(p) -> None:
    p.add_argument("--mpc-mode", choices=MPC_MODES, default=None,
                   help="with --mpc: 'shrinking' (default: re-solve the remaining steps to the final time, then "
                        "hold the final state for mpc_hold s) or 'receding' (the same horizon from every state)")


def check_graph_input(target: str, overrides: dict) -> None:
    """The problem (:func:`lca_ros.api.problems.check`) and the ``--set`` node settings (the plant's, the
    graph's), checked before JAX or rclpy loads (InputError, CliError)."""
    from ..api.problems import check  # noqa: PLC0415  (a command loads what it runs)
    from ..api.spec import split_overrides  # noqa: PLC0415  (a command loads what it runs)
    from ..nodes.params import node_settings  # noqa: PLC0415  (a command loads what it runs)

    split = split_overrides(overrides)
    try:
        node_settings(split.node)
    except ValueError as e:
        raise CliError(f"bad node parameter: {e}") from None
    check(target, split.problem)


def cmd_run(args) -> int:
    overrides = with_mpc_mode(parse_set(args.set), args.mpc_mode)
    if args.mpc:
        overrides["mpc"] = True
    check_graph_input(args.scenario, overrides)  # before rclpy starts (the ROS arguments' values: the node's)

    from ..nodes.run import run_node  # noqa: PLC0415  (a command loads what it runs)

    return run_node(args.node, args.scenario, ic=args.ic, seed=args.seed, overrides=overrides, ros_args=args.ros_args,
                    serve=args.serve)


def foxglove_options(args) -> dict:
    """``--foxglove [--foxglove-port PORT] [--foxglove-all]`` as launch() arguments (CliError: a port
    or --foxglove-all without --foxglove)."""
    from ..viz.foxglove import DEFAULT_PORT  # noqa: PLC0415  (a command loads what it runs)

    if not args.foxglove:
        if args.foxglove_port is not None or args.foxglove_all:
            raise CliError("--foxglove-port and --foxglove-all need --foxglove")
        return {}
    port = DEFAULT_PORT if args.foxglove_port is None else args.foxglove_port
    return {"foxglove_port": port, "foxglove_all": args.foxglove_all}


def cmd_launch(args) -> int:
    from ..api.processes import check_nodes  # noqa: PLC0415  (a command loads what it runs)

    overrides = with_mpc_mode(parse_set(args.set), args.mpc_mode)
    check_graph_input(args.scenario, overrides)  # before the launcher loads (rclpy, JAX); its preflight: the rest
    check_nodes(args.nodes)
    if args.serve:
        return cmd_serve(args)

    if args.render is not None:
        check_render(args.render)
    from ..api.launcher import GraphError, launch  # noqa: PLC0415  (a command loads what it runs)

    limit_stderr(burst=20)  # the launcher's reader of the graph's topics: bounded under a flood as the nodes are
    try:
        s = launch(args.scenario, ic=args.ic, seed=args.seed, overrides=overrides, mpc=args.mpc,
                   record=args.record, timeout=args.timeout, startup_timeout=args.startup_timeout,
                   log_dir=args.log_dir, verbose=not args.quiet, nodes=args.nodes, namespace=args.namespace,
                   params_file=args.params_file, ros_args=args.ros_args, **foxglove_options(args))
    except GraphError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        print("interrupted: graph stopped", file=sys.stderr)
        return 130
    code = emit_summary(s, args.json)
    if args.render is not None:
        render(args, overrides, s)
    return code


def check_render(path: str) -> None:
    """``--render FILE.gif``: a GIF path, and MuJoCo's off-screen renderer opens (exit 2 naming the Debian
    package where its OpenGL back end is missing), before the run."""
    if not path.lower().endswith(".gif"):
        raise CliError(f"--render {path}: writes a GIF (FILE.gif)")
    from ..mujoco.render import GLMissing, check_gl  # noqa: PLC0415  (mujoco only to render)

    try:
        check_gl()
    except GLMissing as e:
        raise CliError(str(e)) from None


def render(args, overrides: dict, s: dict) -> None:
    """The closed loop's recorded states (``closed_loop.x``, from ``x0``) drawn through the scenario's
    ``mujoco_model`` with the first plan (``x``), to ``args.render`` (:mod:`lca_ros.mujoco.render`); a
    unicycle's on the diff-drive base (``robot_model``) with its constraint sets and goal
    (:func:`lca_ros.viz.markers.scene`'s areas)."""
    import numpy as np  # noqa: PLC0415  (as below)

    from .. import api  # noqa: PLC0415  (a command loads what it runs)
    from ..api.spec import split_overrides  # noqa: PLC0415  (as above)
    from ..core.robot import RobotSettings, is_unicycle  # noqa: PLC0415  (as above)
    from ..mujoco.render import render_gif  # noqa: PLC0415  (mujoco only to render)
    from ..viz.markers import scene  # noqa: PLC0415  (as above)

    problem = api.resolve(args.scenario, ic=args.ic, seed=args.seed, overrides=split_overrides(overrides).problem
                          ).problem.replace(x0=np.asarray(s["x0"], dtype=float))
    model, areas = None, ()
    if is_unicycle(problem):
        model = overrides.get("robot_model", RobotSettings().robot_model)
        areas = [(sh.kind, sh.center, sh.scale, sh.color) for sh in scene(problem, np.asarray(s["r"])).shapes
                 if sh.kind in ("cube", "cylinder")]
    try:
        n = render_gif(args.render, problem, [s["x0"], *s["closed_loop"]["x"]], plan_x=s["x"], model=model,
                       areas=areas)
    except ValueError as e:
        raise CliError(f"--render: {e}") from None
    print(f"rendered {n} frames to {args.render}", file=sys.stderr)


def cmd_serve(args) -> int:
    """``lca-ros launch SCENARIO --serve``: the graph stays up and serves its Solve action until Ctrl-C."""
    for flag, given in (("--record", args.record), ("--foxglove", args.foxglove), ("--json", args.json),
                        ("--render", args.render)):
        if given:
            raise CliError(f"{flag} is for a one-shot launch; a serving graph answers each goal to its client")

    from ..api.launcher import GraphError  # noqa: PLC0415  (a command loads what it runs)
    from ..api.serving import serve  # noqa: PLC0415  (a command loads what it runs)

    limit_stderr(burst=20)
    try:
        return serve(args.scenario, ic=args.ic, seed=args.seed,
                     overrides=with_mpc_mode(parse_set(args.set), args.mpc_mode), mpc=args.mpc,
                     startup_timeout=args.startup_timeout, log_dir=args.log_dir, verbose=not args.quiet,
                     nodes=args.nodes, namespace=args.namespace, params_file=args.params_file, ros_args=args.ros_args,
                     timeout=args.timeout)
    except GraphError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code


def cmd_graphs(args) -> int:
    """``lca-ros graphs``: the serving graphs on the domain (their ``server_info`` and health)."""
    from ..api import jsonsafe  # noqa: PLC0415  (a command loads what it runs)
    from ..client import discover  # noqa: PLC0415  (a command loads what it runs)
    from ..graph.auth import key_from_env  # noqa: PLC0415  (a command loads what it runs)

    try:
        key = key_from_env()
    except ValueError as e:
        raise CliError(str(e)) from None
    found = discover(args.wait, key)
    if args.json:
        print(jsonsafe.dumps({"graphs": found}))
        return 0
    if not found:
        print("no serving graph on this domain (lca-ros launch SCENARIO --serve)", file=sys.stderr)
        return 0
    print(f"{'namespace':<16} {'scenario':<26} {'settings':<17} {'host':<14} {'serving':<10} {'queue':>5}  health")
    for g in found:
        queue = "-" if g["queue_length"] is None else g["queue_length"]
        health = g["health"] or "(no diagnostics yet)"
        print(f"{g['namespace']:<16} {g['scenario']:<26} {g['settings_hash']:<17} {g['host']:<14} "
              f"{'yes' if g['serving'] == 'yes' else 'no':<10} {queue:>5}  {health}"
              f"{': ' + g['health_message'] if g['health_message'] and g['health'] != 'OK' else ''}")
    return 0


def cmd_manage(args) -> int:
    """``lca-ros manage``: the lifecycle manager of a serving graph whose nodes run elsewhere."""
    from ..api.launcher import GraphError  # noqa: PLC0415  (a command loads what it runs)
    from ..api.serving import manage  # noqa: PLC0415  (a command loads what it runs)
    from ..graph.node import check_namespace  # noqa: PLC0415  (a command loads what it runs)

    try:
        check_namespace(args.namespace)
    except ValueError as e:
        raise CliError(str(e)) from None
    try:
        return manage(args.namespace, args.startup_timeout, args.timeout, args.ros_args)
    except ValueError as e:  # its --ros-args, as rcl refuses them
        raise CliError(str(e)) from None
    except GraphError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code


def cmd_topic(args) -> int:
    from ..graph import introspect as tools  # noqa: PLC0415  (a command loads what it runs)

    if args.topic_command == "list":
        tools.topic_list(wait=args.wait, show_types=args.show_types, file=sys.stdout)
        return 0
    try:
        tools.validate_topic(args.topic)
    except ValueError as e:
        raise CliError(str(e)) from None
    try:
        if args.topic_command == "echo":
            msgs = tools.topic_echo(args.topic, once=args.once, count=args.count, timeout=args.timeout,
                                    file=sys.stdout, no_arr=args.no_arr)
            wanted = 1 if args.once else args.count
            if wanted and len(msgs or ()) < wanted:
                within = f" within {args.timeout:g} s" if args.timeout else ""
                print(f"lca-ros: error: {args.topic}: {len(msgs or ())} of {wanted} message(s){within}",
                      file=sys.stderr)
                return 1
            return 0
        rate = tools.topic_hz(args.topic, duration=args.duration, file=sys.stdout)
        return 0 if rate is not None else 1
    except TimeoutError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return 1


def cmd_node(args) -> int:
    from ..graph import introspect as tools  # noqa: PLC0415  (a command loads what it runs)

    if args.node_command == "list":
        tools.node_list(wait=args.wait, file=sys.stdout)
        return 0
    try:
        tools.node_info(args.name, wait=args.wait, file=sys.stdout)
    except ValueError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return 1
    return 0


def cmd_param(args) -> int:
    from ..graph import params  # noqa: PLC0415  (a command loads what it runs)

    try:
        if args.param_command == "list":
            for name, d in params.param_list(args.node, timeout=args.timeout).items():
                extra = (" (read-only)" if d["read_only"] else "") + (f" range {d['range']}" if d["range"] else "")
                print(f"  {name}: {d['value']!r}{extra}  # {d['description']}" if d["description"]
                      else f"  {name}: {d['value']!r}")
        elif args.param_command == "get":
            print(params.param_get(args.node, args.name, timeout=args.timeout))
        elif args.param_command == "dump":
            print(params.param_dump(args.node, timeout=args.timeout))  # as ros2 param dump: a blank line at the end
        else:
            params.param_set(args.node, args.name, params.parse_value(args.value), timeout=args.timeout)
            print("Set parameter successful")
    except params.ParamError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    return 0


def add_commands(sub) -> None:
    """Add ``run``, ``launch``, ``graphs``, ``manage``, ``topic``, ``node``, ``param`` to ``lca-ros``'s sub-parsers."""
    from ..graph.topics import NAMESPACE, NODES, ROBOT  # noqa: PLC0415  (a command loads what it runs)

    node_params = ("--set also takes the node settings: the plant's (plant_rate_hz, mpc_every, noise_std, ...) and "
                   "the graph's (node_timeout, graph_id); docs/ros2.md lists them all")
    p = sub.add_parser("run", help="run one node of the graph (planner, tracker, dual, plant) or the stand-in robot "
                       "(robot: Twist on /cmd_vel, Odometry on /odom)",
                       epilog=node_params + "; ROS arguments as in any rclpy node after --ros-args: -p NAME:=VALUE, "
                       "--params-file FILE (both win over --set), -r remaps (__ns, __node, topics), --log-level, "
                       "--enclave")
    p.add_argument("node", choices=(*NODES, ROBOT))
    add_problem_args(p)
    p.add_argument("--mpc", action="store_true", help="plant: model predictive control (re-solves)")
    add_mpc_mode(p)
    p.add_argument("--serve", action="store_true",
                   help="a managed (lifecycle) node of a serving graph: configure, activate, ... by "
                        "`lca-ros launch --serve`, `lca-ros manage` or `ros2 lifecycle set`; the plant serves the "
                        "Solve action")
    p.set_defaults(func=cmd_run)

    p = sub.add_parser("launch", help="solve (and run the closed loop) on the node graph",
                       epilog=node_params + "; ROS arguments for every node after --ros-args (-p NAME:=VALUE, "
                       "--params-file, topic remaps, --log-level)")
    add_problem_args(p)
    p.add_argument("--mpc", action="store_true", help="model predictive control in the plant (re-solves)")
    add_mpc_mode(p)
    p.add_argument("--record", metavar="FILE", type=new_bag_dir,
                   help="record every /lca topic to this rosbag2 (MCAP) directory")
    p.add_argument("--timeout", type=positive_seconds, default=None, help="overall limit in seconds after start-up")
    p.add_argument("--startup-timeout", type=positive_seconds, default=180.0, help="seconds allowed for start-up (JIT)")
    p.add_argument("--log-dir", default=None, help="directory for the node logs (default: a temporary one)")
    p.add_argument("--quiet", action="store_true", help="no launcher log lines on stderr")
    p.add_argument("--render", metavar="FILE.gif", default=None,
                   help="after the run, draw the closed loop (its recorded states, the plan in the scene) through the "
                        "scenario's mujoco_model (a unicycle: the diff-drive base's robot_model) off-screen (MuJoCo, "
                        "MUJOCO_GL=egl) to this GIF")
    p.add_argument("--foxglove", action="store_true",
                   help="serve the graph's topics to Foxglove over a WebSocket on 127.0.0.1 (foxglove-sdk)")
    p.add_argument("--foxglove-port", type=int, default=None, metavar="PORT", help="its port (default 8765)")
    p.add_argument("--foxglove-all", action="store_true",
                   help="also the per-iteration Reference, Trajectory and SolveRequest")
    p.add_argument("--namespace", default=NAMESPACE, metavar="NS",
                   help=f"the graph's ROS namespace (default {NAMESPACE}): every node, topic and service in it")
    p.add_argument("--params-file", default=None, metavar="FILE",
                   help="a ROS parameters file every node loads (sections per node: /**/dual, ...; "
                        "`lca-ros docs params` writes one)")
    p.add_argument("--serve", action="store_true",
                   help="keep the graph up as a server: managed (lifecycle) nodes, brought to active, solving the "
                        "goals sent to its Solve action (lca-ros solve SCENARIO --graph, lca_ros.client.GraphClient, "
                        "ros2 action send_goal) until Ctrl-C / SIGTERM; --timeout: serve that long, then stop")
    p.add_argument("--nodes", default=",".join(NODES), metavar="NODE,...",
                   help="start only these nodes here and await the others (`lca-ros run`, e.g. on another "
                        "machine; the launcher logs their command lines)")
    p.set_defaults(func=cmd_launch)

    p = sub.add_parser("graphs", help="the serving graphs on this domain: namespace, scenario, settings hash, host, "
                       "whether it serves, its goal queue and health (from server_info and /diagnostics)")
    p.add_argument("--wait", type=nonnegative_seconds, default=3.0, help="discovery time (s), at least")
    p.add_argument("--json", action="store_true", help="one JSON object: {\"graphs\": [...]}")
    p.set_defaults(func=cmd_graphs)

    p = sub.add_parser("manage", help="bring a serving graph's managed nodes (lca-ros run NODE ... --serve) to "
                       "active and hold them there until Ctrl-C, as nav2's lifecycle_manager")
    p.add_argument("--namespace", default=NAMESPACE, metavar="NS", help=f"the graph's namespace (default {NAMESPACE})")
    p.add_argument("--startup-timeout", type=positive_seconds, default=180.0,
                   help="seconds for the nodes' lifecycle services and each transition")
    p.add_argument("--timeout", type=positive_seconds, default=None, help="hold the graph this long, then stop it")
    p.set_defaults(func=cmd_manage)

    p = sub.add_parser("topic", help="topic introspection (list, echo, hz)")
    tsub = p.add_subparsers(dest="topic_command", required=True)
    q = tsub.add_parser("list", help="topics in the graph")
    q.add_argument("-t", "--show-types", action="store_true")
    q.add_argument("--wait", type=nonnegative_seconds, default=3.0,
                   help="discovery time (s), at least (then until what it sees settles)")
    q = tsub.add_parser("echo", help="print a topic's messages as YAML")
    q.add_argument("topic")
    q.add_argument("--once", action="store_true")
    q.add_argument("--count", type=positive_count, default=None)
    q.add_argument("--timeout", type=positive_seconds, default=None)
    q.add_argument("--no-arr", action="store_true", help="print sequences as their type and length")
    q = tsub.add_parser("hz", help="measure a topic's rate")
    q.add_argument("topic")
    q.add_argument("--duration", type=positive_seconds, default=5.0)
    p.set_defaults(func=cmd_topic)

    p = sub.add_parser("node", help="node introspection (list, info)")
    nsub = p.add_subparsers(dest="node_command", required=True)
    q = nsub.add_parser("list", help="nodes in the graph")
    q.add_argument("--wait", type=nonnegative_seconds, default=3.0,
                   help="discovery time (s), at least (then until what it sees settles)")
    q = nsub.add_parser("info", help="a node's publishers, subscribers and services")
    q.add_argument("name", help="full node name, e.g. /lca/dual")
    q.add_argument("--wait", type=nonnegative_seconds, default=3.0,
                   help="discovery time (s), at least (then until what it sees settles)")
    p.set_defaults(func=cmd_node)

    p = sub.add_parser("param", help="a node's ROS parameters (list, get, set, dump) through its parameter services")
    psub = p.add_subparsers(dest="param_command", required=True)
    q = psub.add_parser("list", help="every parameter with its value, range and description")
    q.add_argument("node", help="full node name, e.g. /lca/dual")
    q = psub.add_parser("get", help="one parameter's value")
    q.add_argument("node")
    q.add_argument("name")
    q = psub.add_parser("set", help="set one parameter (the node may refuse it, with its reason)")
    q.add_argument("node")
    q.add_argument("name")
    q.add_argument("value", help="YAML value: 10, 1e-3, true, rk4")
    q = psub.add_parser("dump", help="every parameter as ros2 param dump prints it (a file --params-file loads)")
    q.add_argument("node")
    for q in psub.choices.values():
        q.add_argument("--timeout", type=positive_seconds, default=5.0,
                       help="seconds to wait for the node's services")
    p.set_defaults(func=cmd_param)
