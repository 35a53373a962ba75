"""``lca-ros faults [--trials N] [--json]``: every trial kind of :data:`.trials.TRIAL_KINDS`, N times,
on real node processes; one table (kind, trials, survived, answer identical to the loopback run,
median time penalty) on stdout, a progress bar (tqdm) on stderr."""

from __future__ import annotations

import os
import signal
import statistics
import sys
import threading
import time

import numpy as np
from tqdm import tqdm

from .trials import DEFAULT_TRIAL_LIMIT_S, TRIAL_KINDS, TRIAL_LIMIT_S, Context, Trial

__all__ = ["format_table", "run_report", "run_trial", "stop_children"]


def stop_children() -> list[int]:
    """SIGKILL every child process of this one and its process group (the node processes, an
    impostor, a launch subprocess of a trial that did not end); returns their pids."""
    me, out = os.getpid(), []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as fh:
                ppid = int(fh.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        if ppid != me:
            continue
        pid = int(entry)
        try:
            if os.getpgid(pid) == pid:
                os.killpg(pid, signal.SIGKILL)
            else:
                os.kill(pid, signal.SIGKILL)
            out.append(pid)
        except (ProcessLookupError, PermissionError):
            pass
    return out


def run_trial(function, ctx, rng, index: int, limit_s: float, grace_s: float = 30.0) -> Trial:
    """``function(ctx, rng, index)`` (a trial) with a time limit: a trial still running after
    ``limit_s`` s is a failed one with that reason, what it started is stopped
    (:func:`stop_children`; ``grace_s`` for the trial to unwind) and the report goes on; a trial
    that raises is a failed one with the error."""
    box: dict = {}

    def run() -> None:
        try:
            box["trial"] = function(ctx, rng, index)
        except Exception as e:  # noqa: BLE001  (a trial's error is its result, not the report's end)
            box["error"] = e

    thread = threading.Thread(target=run, daemon=True, name=f"trial-{index}")
    t0 = time.monotonic()
    thread.start()
    thread.join(limit_s)
    if thread.is_alive():
        stopped = stop_children()
        thread.join(grace_s)  # (what it waits for is gone; a daemon thread is left behind where it still hangs)
        return Trial(False, None, None, f"trial {index}: did not end within its time limit of {limit_s:g} s "
                     f"(stopped {len(stopped)} process(es) it started)")
    if "error" in box:
        e = box["error"]
        return Trial(False, None, None, f"trial {index}: failed after {time.monotonic() - t0:.1f} s: "
                     f"{type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}")
    return box["trial"]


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
    try:
        for name in names:
            results = []
            for i in range(trials):
                bar.set_description(name[:40])
                results.append(run_trial(TRIAL_KINDS[name][1], ctx, rng, i,
                                         TRIAL_LIMIT_S.get(name, DEFAULT_TRIAL_LIMIT_S)))
                bar.update(1)
            rows.append(_row(name, TRIAL_KINDS[name][0], results))
            ctx.close()  # a kind's serving graph goes with it (the next kind may launch its own in /lca)
    finally:
        ctx.close()  # the serving graphs the input and forged-ids trials shared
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
               "Penalty: hostile input and forged ids (one serving graph per kind), the executed goal's extra "
               "wall time over the same goal on that graph without the fault; node faults, fault to exit; "
               "two hosts and loss (one split serving graph per kind), the goal's solve time over the same "
               "goal's on a loopback serving graph.")
    for r in report["rows"]:
        for f in r["failures"]:
            out.append(f"  failed: {r['kind']}: {f}")
        for f in r.get("skipped", []):
            out.append(f"  {r['kind']}: {f}")
    return "\n".join(out)
