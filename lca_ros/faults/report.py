"""``lca-ros faults [--trials N] [--json]``: every trial kind of :data:`.trials.TRIAL_KINDS`, N times,
on real node processes; one table (kind, trials, survived, answer identical to the loopback run,
median time penalty) on stdout, a progress bar (tqdm) on stderr."""

from __future__ import annotations

import json
import statistics
import sys
import time

import numpy as np


def run_report(trials: int = 3, kinds: list[str] | None = None, seed: int = 0, progress: bool = True,
               log_root: str | None = None) -> dict:
    """Run ``trials`` trials of each kind (all of :data:`TRIAL_KINDS`, or ``kinds``): the rows of the table."""
    from tqdm import tqdm

    from .trials import TRIAL_KINDS, Context

    names = list(TRIAL_KINDS) if kinds is None else kinds
    unknown = [k for k in names if k not in TRIAL_KINDS]
    if unknown:
        raise ValueError(f"unknown trial kind(s) {unknown}; expected some of {list(TRIAL_KINDS)}")
    t0 = time.monotonic()
    ctx = Context.create(log_root=log_root)
    rng = np.random.default_rng(seed)
    rows = []
    bar = tqdm(total=trials * len(names), file=sys.stderr, disable=not progress, unit="trial")
    for name in names:
        results = []
        for i in range(trials):
            bar.set_description(name[:40])
            results.append(TRIAL_KINDS[name][1](ctx, rng, i))
            bar.update(1)
        rows.append(_row(name, TRIAL_KINDS[name][0], results))
    bar.close()
    return {"scenario": ctx.scenario, "loopback_run_s": ctx.baseline_s, "loopback_iterations": ctx.iterations,
            "trials_per_kind": trials, "total_s": time.monotonic() - t0, "rows": rows}


def _row(name: str, what: str, results: list) -> dict:
    identical = [r.identical for r in results if r.identical is not None]
    penalties = [r.penalty_s for r in results if r.penalty_s is not None]
    return {"kind": name, "what": what, "trials": len(results), "survived": sum(r.survived for r in results),
            "identical": sum(identical) if identical else None,
            "median_penalty_s": statistics.median(penalties) if penalties else None,
            "failures": [r.detail for r in results if not r.survived or r.identical is False][:5]}


def format_table(report: dict) -> str:
    """The report as a text table."""
    head = ("trial kind", "trials", "survived", "identical", "median penalty s")
    lines = [[f"{r['kind']}: {r['what']}", str(r["trials"]), str(r["survived"]), "-" if r["identical"] is None else str(r["identical"]),
              "-" if r["median_penalty_s"] is None else f"{r['median_penalty_s']:.2f}"] for r in report["rows"]]
    width = [max(len(h), *(len(l[i]) for l in lines)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells, width)))  # noqa: E731
    out = [fmt(head), fmt(["-" * w for w in width]), *(fmt(l) for l in lines)]
    out.append(f"{report['scenario']}: loopback run {report['loopback_run_s']:.1f} s, "
               f"{report['loopback_iterations']} ADMM iterations; {report['total_s'] / 60:.1f} min in all. "
               "Penalty: hostile input, extra wall time over the loopback run; node faults, fault to exit.")
    for r in report["rows"]:
        for f in r["failures"]:
            out.append(f"  failed: {r['kind']}: {f}")
    return "\n".join(out)


def cmd_faults(args) -> int:
    """The ``faults`` command: 0 when every trial survived, 1 otherwise."""
    from ..cli import CliError
    from .trials import TRIAL_KINDS

    if args.trials < 1:
        raise CliError(f"--trials must be an integer >= 1, got {args.trials}")
    bad = [k for k in args.kind or [] if k not in TRIAL_KINDS]
    if bad:
        raise CliError(f"--kind {bad[0]!r}: expected one of {', '.join(TRIAL_KINDS)}")
    report = run_report(args.trials, kinds=args.kind or None, seed=args.seed, progress=not args.quiet,
                        log_root=args.log_dir)
    if args.json:
        from .. import jsonsafe

        print(jsonsafe.dumps(report))
    else:
        print(format_table(report))
    return 0 if all(r["survived"] == r["trials"] for r in report["rows"]) else 1


def add_command(sub) -> None:
    """``lca-ros faults`` on the CLI's subparsers."""
    p = sub.add_parser("faults", help="fault-injection report: node faults and hostile input on real node processes")
    p.add_argument("--trials", type=int, default=3, help="trials per kind (default 3)")
    p.add_argument("--kind", action="append", metavar="KIND",
                   help="only this trial kind (repeatable: kill, stop, kill-mpc, stop-mpc, kill-launcher, "
                        "input-layout, input-truncated, input-length, input-nonfinite, input-ids, input-goals, "
                        "input-goal_flood, input-request_flood); default all")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="the report as JSON")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--log-dir", default=None, help="keep each trial's node logs here")
    p.set_defaults(func=cmd_faults)
