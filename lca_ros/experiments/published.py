"""The figures docs/results.md reports, from a committed result file (``lca-ros docs results``).

``lca-ros experiment all --ics 20 --seed 0`` writes ``results/NAME/results.json``;
``lca-ros docs results --from results`` keeps of them what the page reports (each row's
statistics and, per start, the outcome: success, converged, stop reason, counts, cost, terminal
error) in :data:`RESULTS_FILE`, with where and when it was measured, and prints the page's
generated block; ``lca-ros docs results --check docs/results.md`` compares the page's block
with the one the committed file gives (``tests/experiments/test_results_page.py``, no solve).
``tests/experiments/test_experiments.py`` regenerates the first starts of every row and holds
them to the committed per-start outcomes.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import re
from pathlib import Path

from . import tables
from .paper import VARIANT_SUFFIX, paper_row

__all__ = ["ENTRY_KEYS", "GOAL_ROWS", "RESULTS_FILE", "block_of", "collect", "load", "page_block", "row_stats_of",
           "same_isa_as_the_file", "save"]

#: the committed result file (repository-relative)
RESULTS_FILE = "docs/paper_results.json"

#: what is kept of each start's entry
ENTRY_KEYS = ("ic", "converged", "success", "stop_reason", "oracle_calls", "admm_iterations", "cost",
              "terminal_error", "error")

#: the rows of the "half the paper's oracle calls" table: (its label, experiment, row label, before)
#: ``before``: this project's defaults before over-relaxation and the spectral rule (rho0 = 25,
#: balancing, 2 iLQR iterations, stall window 150), (oracle calls, success %, converged %) as
#: docs/results.md reported them from ``experiment all --ics 20`` at those defaults; not regenerated.
GOAL_ROWS = (
    ("cart-pole", "cartpole", "Ours", (318.4, 10, 100)),
    ("unicycle", "unicycle", "Ours", (81.3, 100, 100)),
    ("corridor", "unicycle", "Ours (corridor)", (125.5, 100, 100)),
    ("low order", "unicycle", "Ours (low order)", (60.9, 100, 100)),
    ("low order + corridor", "unicycle", "Ours (low order corr.)", (110.3, 100, 100)),
    ("+ speed limit", "unicycle", "Ours (low order, corr., vel constr)", (375.9, 100, 50)),
    ("quadrotor", "quadrotor", "Ours", (329.8, 100, 100)),
    ("low-order quadrotor", "quadrotor", "Ours (low order)", (941.0, 100, 100)),
)


def _entry(e: dict) -> dict:
    return {k: e.get(k) for k in ENTRY_KEYS}


def _machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    isa = " AVX2" if same_isa_as_the_file() else ""
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.machine()}{isa}"


def collect(run_dir: str | Path) -> dict:
    """The result file's object from an ``experiment all`` output folder (``run_dir/NAME/results.json``),
    run on this machine: ``measured`` is when its last results.json was written, ``command`` the
    run's (its starts and seed)."""
    from .studies import NAMES  # noqa: PLC0415  (studies imports the API: the page's check needs none of it)

    run_dir = Path(run_dir)
    files = [run_dir / name / "results.json" for name in NAMES]
    results = [json.loads(f.read_text()) for f in files]
    for f, res in zip(files, results):
        if not res.get("complete"):
            raise ValueError(f"{f} is not complete")
    runs = {(res["n_ics"], res["seed"]) for res in results}
    if len(runs) != 1:
        raise ValueError(f"{run_dir}: the experiments ran from different starts or seeds {sorted(runs)}")
    (n_ics, seed), = runs
    when = datetime.datetime.fromtimestamp(max(f.stat().st_mtime for f in files), datetime.timezone.utc)
    out = {"command": f"lca-ros experiment all --ics {n_ics} --seed {seed}",
           "measured": when.strftime("%Y-%m-%d %H:%M UTC"), "machine": _machine(), "experiments": {}}
    for name, res in zip(NAMES, results):
        out["experiments"][name] = {
            "title": res["title"], "n_ics": res["n_ics"], "seed": res["seed"], "rows": res["rows"],
            "row_times": res.get("row_times", {}),
            "entries": {label: [_entry(e) for e in entries] for label, entries in res["entries"].items()},
        }
    return out


def save(obj: dict, path: str | Path) -> None:
    """The result file: one line per row and per start (small diffs)."""
    lines = ["{", f' "command": {json.dumps(obj["command"])},', f' "measured": {json.dumps(obj["measured"])},',
             f' "machine": {json.dumps(obj["machine"])},', ' "experiments": {']
    names = list(obj["experiments"])
    for i, name in enumerate(names):
        e = obj["experiments"][name]
        lines.append(f'  {json.dumps(name)}: {{')
        for key in ("title", "n_ics", "seed"):
            lines.append(f'   {json.dumps(key)}: {json.dumps(e[key])},')
        lines.append(f'   "row_times": {json.dumps(e["row_times"])},')
        lines.append('   "rows": [')
        lines.append(",\n".join(f"    {json.dumps(r)}" for r in e["rows"]))
        lines.append('   ],')
        lines.append('   "entries": {')
        labels = list(e["entries"])
        for j, label in enumerate(labels):  # a row's starts as columns: one line per key
            cols = {k: [x[k] for x in e["entries"][label]] for k in ENTRY_KEYS}
            lines.append(f'    {json.dumps(label)}: {{')
            lines.append(",\n".join(f"     {json.dumps(k)}: {json.dumps(v)}" for k, v in cols.items()))
            lines.append('    }' + ("," if j < len(labels) - 1 else ""))
        lines.append('   }')
        lines.append('  }' + ("," if i < len(names) - 1 else ""))
    lines += [" }", "}"]
    text = "\n".join(lines) + "\n"
    Path(path).write_text(text)
    if load(path)["experiments"] != obj["experiments"]:  # what is written reads back
        raise AssertionError(f"{path} does not read back as written")


def load(path: str | Path) -> dict:
    """The result file, each row's starts as a list of entries (``ENTRY_KEYS``)."""
    obj = json.loads(Path(path).read_text())
    for e in obj["experiments"].values():
        e["entries"] = {label: [dict(zip(cols, vals)) for vals in zip(*cols.values())]
                        for label, cols in e["entries"].items()}
    return obj


def row_stats_of(obj: dict, name: str) -> list[dict]:
    """The rows of experiment ``name`` recomputed from the file's per-start entries (wall times
    aside: the entries keep none)."""
    from .studies import EXPERIMENTS  # noqa: PLC0415  (studies imports the API: the page's check needs none of it)

    e = obj["experiments"][name]
    out = []
    for row in EXPERIMENTS[name].rows:
        entries = [{**x, "wall_time_s": 0.0} for x in e["entries"][row.label]]
        out.append(tables.row_stats(name, row.label, row.scenario, row.method, entries))
    return out


def _table(name: str, e: dict) -> list[str]:
    lines = [f"**{e['title']}** ({e['n_ics']} seeded initial states, seed {e['seed']})", "",
             "| " + " | ".join(tables.COLUMNS) + " |",
             "|" + "|".join([":---"] + ["---:"] * (len(tables.COLUMNS) - 1)) + "|"]
    lines += ["| " + " | ".join(tables.row_cells(name, row)) + " |" for row in e["rows"]]
    return lines


def _goal_table(obj: dict) -> list[str]:
    lines = ["| Row | Paper | Goal (half) | Before | Paper's ADMM (ours, `variant=paper`) | Ours now "
             "| Ours: success / converged (before) |", "|:---|---:|---:|---:|---:|---:|---:|"]
    for label, name, row_label, (before, b_succ, b_conv) in GOAL_ROWS:
        rows = {r["method"]: r for r in obj["experiments"][name]["rows"]}
        ours, paper_variant = rows[row_label], rows[row_label + VARIANT_SUFFIX]
        paper = paper_row(name, row_label)[0]
        lines.append(f"| {label} | {paper:g} | {paper / 2:.0f} | {before:g} | {paper_variant['oracle_calls_mean']:.1f} "
                     f"| **{ours['oracle_calls_mean']:.1f}** | {100 * ours['success_rate']:.0f} / "
                     f"{100 * ours['converged_rate']:.0f} ({b_succ} / {b_conv}) |")
    return lines


def page_block(obj: dict) -> str:
    """docs/results.md's generated block: the paper's tables and the goal table, with their source."""
    lines = [f"Measured {obj['measured']} by `{obj['command']}` on {obj['machine']} "
             f"(`{RESULTS_FILE}`; wall times are that run's, on a machine shared with other work)."]
    for name, e in obj["experiments"].items():
        lines += [""] + _table(name, e)
    lines += ["", "**Oracle calls against the goal of half the paper's** (mean over the starts; *before*: this "
              "project's defaults before over-relaxation and the spectral rule, i.e. rho0 = 25, balancing, 2 "
              "iLQR iterations, stall window 150, measured once and not regenerated; success / converged in %):",
              ""] + _goal_table(obj)
    return "\n".join(lines)


def block_of(text: str) -> str | None:
    """The generated block of a page's ``text`` (None: none)."""
    m = re.search(r"<!-- results: generated by lca-ros docs results -->\n(.*?)<!-- /results -->", text, re.S)
    return None if m is None else m.group(1).removesuffix("\n")


def same_isa_as_the_file() -> bool:
    """Whether this process computes as the committed file's run did (x86-64 with AVX2, XLA and
    NumPy at their default instruction sets): there its per-start outcomes are reproduced exactly;
    elsewhere a start's success may flip (rounding near the success radius or a branch of the
    line search)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return False
    if "xla_cpu_max_isa" in os.environ.get("XLA_FLAGS", "") or os.environ.get("NPY_DISABLE_CPU_FEATURES"):
        return False
    try:
        return " avx2" in Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
