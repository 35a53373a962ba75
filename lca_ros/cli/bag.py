"""``lca-ros bag plot BAG [--out FILE]``: a recorded bag to a PNG (:mod:`lca_ros.viz.bagplot`)."""

from __future__ import annotations

import sys

from .common import EXIT_INPUT, EXIT_OK

__all__ = ["add_commands", "cmd_bag_plot"]


def cmd_bag_plot(args) -> int:
    """``lca-ros bag plot``: the PNG's path on stdout; a bad bag or --out is one line on stderr, exit 2."""
    from ..viz.bagplot import plot_bag  # noqa: PLC0415  (a command loads what it runs)

    try:
        info = plot_bag(args.bag, args.out)
    except ValueError as e:
        print(f"lca-ros: error: {e}", file=sys.stderr)
        return EXIT_INPUT
    print(f"{info['out']}: plan {info['plan_points']} points, executed {info['executed_points']} points, "
          f"{info['markers_drawn']} markers")
    return EXIT_OK


def add_commands(sub) -> None:
    """Add ``bag plot BAG [--out FILE]`` to the ``lca-ros`` sub-parsers."""
    p = sub.add_parser("bag", help="recorded bags (plot)")
    bsub = p.add_subparsers(dest="bag_command", required=True)
    q = bsub.add_parser("plot", help="the executed path, the plan and the constraint markers of a bag as a PNG")
    q.add_argument("bag", help="rosbag2 directory written by lca-ros launch --record")
    q.add_argument("--out", default=None, metavar="FILE", help="the PNG (default: BAG.png)")
    q.set_defaults(func=cmd_bag_plot)
