"""``lca-ros bench``: medians and ratios side by side (:mod:`lca_ros.experiments.bench`)."""

from __future__ import annotations

__all__ = ["add_commands", "cmd_bench"]


def cmd_bench(args) -> int:
    if args.fleet:
        from ..faults.fleet import print_fleet  # noqa: PLC0415  (netns and rclpy only with --fleet)

        return print_fleet(args.fleet)
    from ..experiments.bench import main as bench_main  # noqa: PLC0415  (a command loads what it runs)

    return bench_main(args)


def add_commands(sub) -> None:
    """``bench``."""
    p = sub.add_parser("bench", help="benchmark: medians and ratios side by side")
    p.add_argument("scenarios", nargs="*", help="scenarios (default: a representative set)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--ics", type=int, default=5, help="initial states per scenario")
    p.add_argument("--graph", action="store_true", help="also time the node graph against the in-process solve")
    p.add_argument("--batch", action="store_true",
                   help="instead: batched solves per second at batch 1, 20, 200, 1000 against one-by-one solves, "
                        "memory per start")
    p.add_argument("--baseline", default=None, metavar="REF",
                   help="instead: the in-process rows for git commit REF beside the working tree, in one run")
    p.add_argument("--startup", action="store_true",
                   help="instead: only the start-up row (lca-ros --help, a refusal, solve unicycle: whole processes)")
    p.add_argument("--fleet", type=int, nargs="+", default=None, metavar="N",
                   help="instead: N serving graphs on N hosts (network namespaces; root, ip) and one client: the "
                        "fan-out against one graph, and one host killed mid-sweep")
    p.add_argument("--sizes", type=int, nargs="+", default=None, metavar="B", help="batch sizes for --batch")
    p.set_defaults(func=cmd_bench)
