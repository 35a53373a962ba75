"""``lca-ros experiment NAME``: run one of the paper's studies (or all) and write its outputs.

Exit codes: 0 done (failures of single solves are data in the table), 2 bad input
(one line on stderr).
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from .common import EXIT_INPUT, EXIT_OK

__all__ = ["add_commands", "cmd_closed_loop", "cmd_experiment"]


def _names() -> tuple[str, ...]:
    """The studies' names (``experiments.studies.NAMES``), from their file, without loading the studies (JAX)."""
    from ..scenarios.data import experiments  # noqa: PLC0415  (a command loads what it runs)

    return tuple(experiments()["experiments"])


def add_commands(sub) -> None:
    """Add the ``experiment`` subcommand to an ``argparse`` subparsers object."""
    names = _names()
    p = sub.add_parser("experiment", help="run a study of the paper (tables 1-3, figures) over seeded initial states")
    p.add_argument("name", metavar="NAME", help=f"one of {', '.join(names)}, all (the paper's tables), or "
                   "closed-loop (the robustness study of the closed loop, not part of all)")
    p.add_argument("--ics", type=int, default=20, help="initial states per row (default 20, as the paper)")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial-state draw")
    p.add_argument("--out", default=None,
                   help="output folder (default results/NAME; for all, results/ with one folder per study)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the rows")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--no-batch", action="store_true",
                   help="solve every initial state on its own (default: a row's starts in one batched call where "
                        "its solver batches)")
    p.add_argument("--graph-ics", type=int, default=None,
                   help="closed-loop: starts of the node-graph MPC row per system, each an executed goal to one "
                        "serving graph per system (default: --ics, all; 0: none)")
    p.add_argument("--graphs", default=None, metavar="all|NS,NS",
                   help="closed-loop: the node-graph rows on serving graphs already up (all: every one on the "
                        "domain; each system's starts spread over the graphs serving it, started with --serve --mpc)")
    p.add_argument("--systems", default=None, metavar="NAME[,NAME...]",
                   help="closed-loop: only these of its systems (default: all; SCENARIO@MODEL names a MuJoCo row)")
    p.set_defaults(func=cmd_experiment)


def _error(msg: str) -> int:
    print(f"lca-ros: error: {msg}", file=sys.stderr)
    return EXIT_INPUT


def cmd_experiment(args) -> int:
    if args.name == "closed-loop":
        return cmd_closed_loop(args)
    if args.name != "all" and args.name not in _names():  # the input before the studies load (JAX)
        return _error(f"unknown experiment {args.name!r}; expected one of {', '.join(_names())}, all")
    if args.ics < 1:
        return _error(f"--ics must be >= 1, got {args.ics}")

    from ..experiments import studies as experiments  # noqa: PLC0415  (a command loads what it runs)
    from ..experiments import tables  # noqa: PLC0415  (a command loads what it runs)

    names = list(experiments.NAMES) if args.name == "all" else [args.name]
    if args.name == "all":
        base = Path(args.out) if args.out else Path("results")
        dirs = {n: base / n for n in names}
    else:
        base = Path(args.out) if args.out else Path("results") / args.name
        dirs = {args.name: base}

    from tqdm import tqdm  # noqa: PLC0415  (a command loads what it runs)

    bar = tqdm(total=experiments.n_solves(names, args.ics), file=sys.stderr, unit="solve",
               disable=args.no_progress, dynamic_ncols=True)

    def progress(row, ic, run):
        e = run.entry
        bar.set_description(f"{row.label} [{row.scenario}/{row.method}]", refresh=False)
        bar.set_postfix_str(f"ic {ic}: " + ("ERROR" if e.get("error") else
                            f"{'ok' if e['success'] else 'fail'}, {e['oracle_calls']} calls"), refresh=False)
        bar.update(1)

    t0 = time.perf_counter()
    results = {}
    try:
        for n in names:
            results[n] = experiments.run_experiment(n, args.ics, args.seed, dirs[n], progress=progress,
                                                    batch=not args.no_batch)
    except KeyboardInterrupt:
        print("interrupted (results.json holds the rows computed so far)", file=sys.stderr)
        return 130
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0

    md = "\n".join(tables.markdown(n, r.experiment.title, r.rows, r.n_ics, r.seed, experiments.table_notes(r))
                   for n, r in results.items())
    if args.name == "all":
        base.mkdir(parents=True, exist_ok=True)
        (base / "table.md").write_text(md)
        (base / "results.json").write_text(json.dumps({"experiments": {n: {"rows": r.rows} for n,
                                                                       r in results.items()}}, indent=1))

    lines = [md]
    for n, r in results.items():
        lines.append(f"{n}: {len(r.files)} figure(s) in {r.out_dir}/ ({', '.join(r.files)}); {r.elapsed_s:.1f} s")
        rt = r.row_times
        bt = sum(t["seconds"] for t in rt.values() if t["batched"])
        st = sum(t["seconds"] for t in rt.values() if not t["batched"])
        lines.append(f"  solve time: {bt:.2f} s in {sum(t['batched'] for t in rt.values())} batched row(s), "
                     f"{st:.2f} s in {sum(not t['batched'] for t in rt.values())} row(s) solved start by start")
        for k, v in r.figure_errors.items():
            lines.append(f"  figure error ({k}): {v}")
        for row in r.rows:
            if row["n_errors"]:
                lines.append(f"  {row['method']}: {row['n_errors']} solve(s) raised; see results.json")
    lines.append(f"total {elapsed:.1f} s")
    text = "\n".join(lines)
    if args.json:
        obj = ({"experiments": {n: {"rows": r.rows} for n, r in results.items()}} if args.name == "all"
               else {"rows": results[args.name].rows})
        print(text, file=sys.stderr)
        print(json.dumps(obj))
    else:
        print(text)
    return EXIT_OK


def cmd_closed_loop(args) -> int:
    """``lca-ros experiment closed-loop``: the study, its table on stdout (``--json``: the rows),
    ``table.md``, ``results.json`` and the figure in ``--out`` (default ``results/closed-loop``)."""
    if args.ics < 1:  # the counts before the study loads (JAX)
        return _error(f"--ics must be >= 1, got {args.ics}")
    if args.graph_ics is not None and args.graph_ics < 0:
        return _error(f"--graph-ics must be >= 0, got {args.graph_ics}")
    graphs = args.graphs
    if graphs is not None and graphs != "all":
        graphs = [n.strip() for n in graphs.split(",") if n.strip()]
        bad = [n for n in graphs if not n.startswith("/")] or (not graphs and [args.graphs])
        if bad or len(set(graphs)) != len(graphs):
            return _error(f"--graphs takes all or a comma-separated list of absolute namespaces without repeats, got "
                          f"{args.graphs!r}")

    from tqdm import tqdm  # noqa: PLC0415  (a command loads what it runs)

    from ..experiments.closed_loop import SYSTEMS, n_runs, run  # noqa: PLC0415  (a command loads what it runs)

    systems = SYSTEMS if args.systems is None else tuple(n.strip() for n in args.systems.split(",") if n.strip())
    unknown = [n for n in systems if n not in SYSTEMS]
    if unknown or not systems:
        return _error(f"--systems: unknown {', '.join(unknown) or '(none given)'}; the study's systems: "
                      f"{', '.join(SYSTEMS)}")

    graph_ics = args.ics if args.graph_ics is None else args.graph_ics
    out_dir = Path(args.out) if args.out else Path("results") / "closed-loop"
    bar = tqdm(total=n_runs(args.ics, graph_ics, systems), file=sys.stderr, unit="run", disable=args.no_progress,
               dynamic_ncols=True)

    def progress(what: str) -> None:
        bar.set_description(what, refresh=False)
        bar.update(1)

    try:
        out = run(args.ics, args.seed, graph_ics, systems, out_dir=out_dir, progress=progress, graphs=graphs)
    finally:
        bar.close()
    text = out["table"] + f"\nfigure: {out['figure']}; {out['elapsed_s']:.1f} s"
    if args.json:
        print(text, file=sys.stderr)
        print(json.dumps({"rows": out["rows"]}))
    else:
        print(text)
    return EXIT_OK
