"""``lca-ros``: the command line, a module per command group, thin over :mod:`lca_ros.api`.

It may import everything; nothing imports it (``python -m lca_ros`` and the entry points call
:func:`main`). Exit codes: see :mod:`.common`.
"""

from __future__ import annotations

import sys

from . import bag, bench, docs, experiment, faults, graph, solve
from .common import EXIT_ERROR, EXIT_INPUT, EXIT_OK, GRAPH_COMMANDS, ArgumentParser, CliError


def build_parser() -> ArgumentParser:
    parser = ArgumentParser(prog="lca-ros",
                            description="Optimal control as a layered control architecture (ADMM) on a ROS 2 "
                                        "node graph.")
    sub = parser.add_subparsers(dest="command", required=True)
    solve.add_commands(sub)
    bench.add_commands(sub)
    graph.add_commands(sub)
    experiment.add_commands(sub)
    bag.add_commands(sub)
    faults.add_commands(sub)
    docs.add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from ..api import InputError  # noqa: PLC0415  (a command loads what it runs)

    parser = build_parser()
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if "--ros-args" in argv:  # ROS arguments go to rcl in the node, as in `ros2 run`
        from ..graph.node import split_ros_args  # noqa: PLC0415  (a command loads what it runs)

        argv, ros_args = split_ros_args(argv)
    args = parser.parse_args(argv)
    args.ros_args = ros_args
    try:
        if ros_args and args.command not in ("run", "launch", "manage"):
            raise CliError("--ros-args is for `lca-ros run NODE ...`, `lca-ros launch ...` (every node) and "
                           "`lca-ros manage` (its node)")
        if getattr(args, "seed", 0) < 0:
            raise CliError(f"--seed must be >= 0, got {args.seed}")
        if args.command in GRAPH_COMMANDS:  # before any node (a DDS participant) exists
            from ..graph.env import domain_id  # noqa: PLC0415  (a command loads what it runs)

            try:
                domain_id()
            except ValueError as e:
                raise CliError(str(e)) from None
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # e.g. piped into `head`
        sys.stderr.close()
        return EXIT_OK
    except CliError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return e.code
    except InputError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except ValueError as e:
        # an InfeasiblePlanError exists only where its module (cvxpy's planner) was loaded: not imported for this
        sets = sys.modules.get("lca_ros.core.planner.sets")
        if sets is not None and isinstance(e, sets.InfeasiblePlanError):
            print(f"lca-ros: error: infeasible planning problem: {e}", file=sys.stderr)
            return EXIT_INPUT
        print(f"lca-ros: error: ValueError: {e}", file=sys.stderr)
        return EXIT_ERROR
    except Exception as e:  # noqa: BLE001 - the last resort: one line, exit 1
        print(f"lca-ros: error: {type(e).__name__}: {e}", file=sys.stderr)
        return EXIT_ERROR


def _ros2_run(node: str) -> int:
    """``ros2 run lca_ros NODE ARGS...`` (the entry points of ament/lca_ros/setup.py) = ``lca-ros run NODE ARGS...``."""
    return main(["run", node, *sys.argv[1:]])


def ros2_run_planner() -> int:
    return _ros2_run("planner")


def ros2_run_tracker() -> int:
    return _ros2_run("tracker")


def ros2_run_dual() -> int:
    return _ros2_run("dual")


def ros2_run_plant() -> int:
    return _ros2_run("plant")


def ros2_run_robot() -> int:
    return _ros2_run("robot")


def ros2_run_manager() -> int:
    """``ros2 run lca_ros manager [--namespace NS]`` = ``lca-ros manage ...`` (the launch file's serve:=true)."""
    return main(["manage", *sys.argv[1:]])


if __name__ == "__main__":
    sys.exit(main())
