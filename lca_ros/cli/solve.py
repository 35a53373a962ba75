"""``lca-ros scenarios`` and ``lca-ros solve``: the in-process solver (one start, or a batch)."""

from __future__ import annotations

import sys

from ..api import jsonsafe
from .common import (
    EXIT_NOT_CONVERGED,
    EXIT_OK,
    CliError,
    add_problem_args,
    emit_summary,
    load_starts,
    parse_ic,
    parse_set,
    positive_seconds,
    print_batch,
)

__all__ = ["add_commands", "cmd_scenarios", "cmd_solve", "solve_many"]


def cmd_scenarios(args) -> int:
    from ..scenarios import SCENARIOS  # noqa: PLC0415  (a command loads what it runs)

    width = max(map(len, SCENARIOS))
    for name, sc in SCENARIOS.items():
        print(f"{name:<{width}}  {sc.summary}")
    return EXIT_OK


def cmd_solve(args) -> int:
    from .. import api  # noqa: PLC0415  (a command loads what it runs)

    ic = parse_ic(args.ic)
    overrides = parse_set(args.set)
    if args.graph is not None or args.graphs is not None:  # the starts as goals to serving graphs
        from .client import solve_on_graph  # noqa: PLC0415  (a command loads what it runs)

        return solve_on_graph(args, ic, overrides)
    if isinstance(ic, range) or args.x0_file:
        return solve_many(args, ic, overrides)
    spec = api.resolve(args.scenario, ic=ic, seed=args.seed, overrides=overrides)
    result = api.solve(spec, args.method)
    return emit_summary(api.summary(spec, result), args.json)


def solve_many(args, ic, overrides: dict) -> int:
    """``--ic A:B`` or ``--x0-file``: every start in one batched solve; exit 0 when all converged."""
    import time  # noqa: PLC0415  (a command loads what it runs)

    import numpy as np  # noqa: PLC0415  (a command loads what it runs)

    from .. import api, scenarios  # noqa: PLC0415  (a command loads what it runs)

    if args.x0_file and (isinstance(ic, range) or str(args.ic) != "0"):
        raise CliError("--x0-file and --ic exclude each other")
    if "x0" in overrides:
        raise CliError("--set x0 gives one start: use --x0-file for several")
    first = ic.start if isinstance(ic, range) else 0
    spec = api.resolve(args.scenario, ic=first, seed=args.seed, overrides=overrides)
    p = spec.problem
    if args.x0_file:
        x0s = load_starts(args.x0_file, p.n, p.name)
        labels = list(range(len(x0s)))
    elif args.scenario in scenarios.SCENARIOS:
        x0s = scenarios.initial_states(args.scenario, ic.stop, args.seed)[ic.start:]
        labels = list(ic)
    else:
        x0s = np.stack([api.resolve(args.scenario, ic=k, seed=args.seed, overrides=overrides).problem.x0 for k in ic])
        labels = list(ic)
    t0 = time.perf_counter()
    results = api.solve_batch(spec, x0s, args.method,
                              note=lambda msg: print(f"lca-ros: note: {msg}", file=sys.stderr))
    elapsed = time.perf_counter() - t0
    summaries = [api.summary(api.with_x0(spec, x0), r) for x0, r in zip(x0s, results)]
    if args.json:
        print(jsonsafe.dumps({"results": summaries}))
    else:
        print_batch(summaries, labels, "start" if args.x0_file else "ic", elapsed)
    return EXIT_OK if all(s["converged"] for s in summaries) else EXIT_NOT_CONVERGED


def add_commands(sub) -> None:
    """``scenarios`` and ``solve``."""
    from ..graph.topics import NAMESPACE  # noqa: PLC0415  (a command loads what it runs)

    sub.add_parser("scenarios", help="list the built-in scenarios").set_defaults(func=cmd_scenarios)
    p = sub.add_parser("solve", help="solve one problem in-process (or a batch of starts: --ic A:B, --x0-file)",
                       allow_abbrev=False)  # (--graph and --graphs: no prefix of one is the other)
    add_problem_args(p, ic_range=True)
    p.add_argument("--method", default="admm", choices=["admm", "ilqr"])
    p.add_argument("--graph", nargs="?", const=NAMESPACE, default=None, metavar="NS",
                   help=f"send the start(s) as Solve goals to the serving graph in namespace NS (default {NAMESPACE}; "
                        "lca-ros launch SCENARIO --serve) instead of solving in-process")
    p.add_argument("--graphs", default=None, metavar="all|NS,NS",
                   help="spread the starts over several serving graphs (all: every one serving this scenario on "
                        "the domain, lca-ros graphs), each kept 4 goals deep; a start whose graph is lost goes to "
                        "another; the answers in start order")
    p.add_argument("--graph-timeout", type=positive_seconds, default=10.0, metavar="S",
                   help="with --graph: seconds to wait for the server")
    p.set_defaults(func=cmd_solve)
