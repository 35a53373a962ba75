"""``lca-ros bench --baseline REF``: the bench's in-process rows for commit ``REF`` beside the working tree.

``REF`` (any git revision of this repository) is exported with ``git archive`` into a temporary
folder; one driver (:data:`DRIVER`, written against the API every commit has: ``api.resolve``,
``api.solve``) then times the same rows in two processes, the baseline's package and the working
tree's, alternating scenario by scenario, so that both sides see the same machine at about the
same time. Per row: the median wall time of a solve (fused where it applies, the default) and of
the layered loop (``fused=False``), over ``ics`` starts x ``repeats``; the iLQR baseline's time per
iteration; and whether the two trees give the same answer (iterations and states).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["DRIVER", "export", "measure", "print_rows"]

#: Times one row in the process it runs in; prints one JSON object.
DRIVER = r"""
import json, statistics, sys, time
import numpy as np
from lca_ros import api
name, variant, ics, repeats = json.loads(sys.argv[1])
def timed(spec, method="admm"):
    t = time.perf_counter(); res = api.solve(spec, method); return res, time.perf_counter() - t
out = {}
for mode, extra in (("solve", {}), ("layered", {"fused": False})):
    specs = [api.resolve(name, ic=i, overrides={"variant": variant, **extra}) for i in range(ics)]
    timed(specs[0])
    times, answers = [], []
    for spec in specs:
        for _ in range(repeats):
            res, dt = timed(spec)
            times.append(dt)
        answers.append([int(res.iterations), np.asarray(res.x).ravel().tolist()])
    out[mode] = {"ms": 1e3 * statistics.median(times), "answers": answers}
if variant == "ours":
    spec = api.resolve(name, ic=0)
    timed(spec, "ilqr")
    per = []
    for _ in range(max(repeats, 10)):
        res, dt = timed(spec, "ilqr")
        per.append(dt / max(int(res.iterations), 1))
    out["ilqr_ms_per_iter"] = 1e3 * statistics.median(per)
print(json.dumps(out))
"""


def export(ref: str, root: Path | None = None) -> Path:
    """Commit ``ref`` of the repository at ``root`` (default: this package's clone) as a folder of
    its files (``git archive``); ValueError naming what is wrong (not a clone, no such commit)."""
    root = Path(root or Path(__file__).resolve().parents[2])
    try:
        sha = subprocess.run(["git", "-C", str(root), "rev-parse", "--verify", f"{ref}^{{commit}}"],
                             capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        raise ValueError(f"--baseline {ref}: not a commit of the git repository at {root}") from None
    dest = Path(tempfile.mkdtemp(prefix=f"lca_ros_baseline_{sha[:8]}_"))
    archive = subprocess.run(["git", "-C", str(root), "archive", sha], capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive, check=True)
    return dest


def _run(tree: Path, row: tuple) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "LCA_ROS_JAX_CACHE": ""}
    out = subprocess.run([sys.executable, "-c", DRIVER, json.dumps(row)], capture_output=True, text=True, env=env,
                         cwd=tree, timeout=3600)
    if out.returncode != 0:
        raise RuntimeError(f"the driver failed on {tree} for {row[:2]}: {out.stderr.strip().splitlines()[-1:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _same(a: list, b: list) -> tuple[bool, float]:
    """Same iterations everywhere, and the largest state difference."""
    iters = all(x[0] == y[0] for x, y in zip(a, b))
    diff = max(float(np.max(np.abs(np.asarray(x[1]) - np.asarray(y[1])))) for x, y in zip(a, b))
    return iters, diff


def measure(ref: str, names, ics: int, repeats: int, progress=print) -> list[dict]:
    """Each row (scenario x variant) timed in the baseline's tree and in the working tree."""
    base = export(ref)
    here = Path(__file__).resolve().parents[2]
    rows = []
    for name in names:
        for variant in ("ours", "paper"):
            row = (name, variant, ics, repeats)
            b, h = _run(base, row), _run(here, row)
            rows.append({"scenario": name, "variant": variant, "base": b, "here": h,
                         "same": {m: _same(b[m]["answers"], h[m]["answers"]) for m in ("solve", "layered")}})
            progress(rows[-1])
    return rows


def print_rows(rows: list[dict], ref: str, file=sys.stdout) -> None:
    head = (f"{'scenario':<34}{'variant':>8}{'solve ms':>10}{'now':>8}{'ratio':>7}{'layered ms':>12}{'now':>8}"
            f"{'ratio':>7}  same answer")
    print(f"in-process rows: {ref} (baseline) beside the working tree, same driver, medians", file=file)
    print(head, file=file)
    print("-" * len(head), file=file)
    for r in rows:
        b, h = r["base"], r["here"]
        same = "; ".join(f"{m}: {'iterations equal' if ok else 'ITERATIONS DIFFER'}, max |dx| {d:.1e}"
                         for m, (ok, d) in r["same"].items())
        label = r["scenario"] if r["variant"] == "ours" else ""
        print(f"{label:<34}{r['variant']:>8}{b['solve']['ms']:>10.1f}{h['solve']['ms']:>8.1f}"
              f"{b['solve']['ms'] / h['solve']['ms']:>7.2f}{b['layered']['ms']:>12.1f}{h['layered']['ms']:>8.1f}"
              f"{b['layered']['ms'] / h['layered']['ms']:>7.2f}  {same}", file=file, flush=True)
    print("(ratio = baseline / now: above 1 is faster now)", file=file)
    print(f"\n{'iLQR per iteration':<34}{'baseline ms':>12}{'now ms':>10}{'ratio':>7}", file=file)
    for r in rows:
        if r["variant"] == "ours" and "ilqr_ms_per_iter" in r["base"]:
            b, h = r["base"]["ilqr_ms_per_iter"], r["here"]["ilqr_ms_per_iter"]
            print(f"{r['scenario']:<34}{b:>12.3f}{h:>10.3f}{b / h:>7.2f}", file=file)
