"""``lca-ros faults [--trials N] [--json]``: every trial kind of :data:`.trials.TRIAL_KINDS`, N times,
on real node processes; one table (kind, trials, survived, answer identical to the loopback run,
median time penalty) on stdout, a progress bar (tqdm) on stderr."""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np
from tqdm import tqdm

from .trials import TRIAL_KINDS, Context

__all__ = ["format_table", "run_report"]


def run_report(trials: int = 3, kinds: list[str] | None = None, seed: int = 0, progress: bool = True,
               log_root: str | None = None) -> dict:
    """Run ``trials`` trials of each kind (all of :data:`TRIAL_KINDS`, or ``kinds``): the rows of the table."""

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
    ran = [r for r in results if not r.skipped]
    identical = [r.identical for r in ran if r.identical is not None]
    penalties = [r.penalty_s for r in ran if r.penalty_s is not None]
    return {"kind": name, "what": what, "trials": len(ran), "survived": sum(r.survived for r in ran),
            "identical": sum(identical) if identical else None,
            "median_penalty_s": statistics.median(penalties) if penalties else None,
            "skipped": sorted({r.detail for r in results if r.skipped}),
            "failures": [r.detail for r in ran if not r.survived or r.identical is False][:5]}


def format_table(report: dict) -> str:
    """The report as a text table."""
    head = ("trial kind", "trials", "survived", "identical", "median penalty s")
    lines = [[f"{r['kind']}: {r['what']}", str(r["trials"]), str(r["survived"]),
              "-" if r["identical"] is None else str(r["identical"]),
              "-" if r["median_penalty_s"] is None else f"{r['median_penalty_s']:.2f}"] for r in report["rows"]]
    width = [max(len(h), *(len(l[i]) for l in lines)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(cells,
                                                                                                      width)))  # noqa: E731
    out = [fmt(head), fmt(["-" * w for w in width]), *(fmt(l) for l in lines)]
    out.append(f"{report['scenario']}: loopback run {report['loopback_run_s']:.1f} s, "
               f"{report['loopback_iterations']} ADMM iterations; {report['total_s'] / 60:.1f} min in all. "
               "Penalty: hostile input, extra wall time over the loopback run; node faults, fault to exit; "
               "two hosts and loss, the graph's solve time over the loopback one's.")
    for r in report["rows"]:
        for f in r["failures"]:
            out.append(f"  failed: {r['kind']}: {f}")
        for f in r.get("skipped", []):
            out.append(f"  {r['kind']}: {f}")
    return "\n".join(out)
