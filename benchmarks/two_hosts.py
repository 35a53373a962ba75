"""Wall time of one graph solve on loopback, on two hosts (network namespaces joined by a veth
pair, lca_ros.faults) and on two hosts with 10 % and 30 % of the UDP packets into host B dropped.

Run as root: ``.venv/bin/python benchmarks/two_hosts.py [--runs 3] [--scenario unicycle]``. Prints,
per case, the median over the runs of the launcher command's wall time and of the graph's solve
time (SolveRequest to the final Dual), the penalty against loopback, the ADMM iterations and
whether every run's answer equals the loopback one (iterations, x, u, r within 1e-9).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

import numpy as np

from lca_ros.faults import netns
from lca_ros.faults.split import solve_split

OPTIONS = {"node_timeout": 60}


def same(a: dict, b: dict) -> bool:
    return a["admm_iterations"] == b["admm_iterations"] and all(
        np.allclose(a[k], b[k], atol=1e-9, rtol=0) for k in ("x", "u", "r"))


def loopback_run(scenario: str) -> tuple[dict, float]:
    """One ``lca-ros launch --json`` on loopback, as a command (as the split runs are)."""
    import json

    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-m", "lca_ros", "launch", scenario, "--json", "--quiet",
                           "--set", f"node_timeout={OPTIONS['node_timeout']}"],
                          capture_output=True, text=True, env=dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST"))
    if proc.returncode != 0:
        sys.exit(f"loopback launch failed: {proc.stderr.strip().splitlines()[-1:]}")
    return json.loads(proc.stdout), time.monotonic() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--scenario", default="unicycle")
    args = ap.parse_args()
    reason = netns.missing()
    if reason:
        print(f"two_hosts: {reason}", file=sys.stderr)
        return 2
    os.environ.setdefault("ROS_DOMAIN_ID", "47")
    rows = {}
    loops = [loopback_run(args.scenario) for _ in range(args.runs)]
    ref = loops[0][0]
    rows["loopback"] = ([w for _, w in loops], [o["graph"]["solve_time_s"] for o, _ in loops],
                        all(same(o, ref) for o, _ in loops), 0)
    with netns.two_hosts() as hosts:
        for label, loss in (("two hosts", 0), ("two hosts, 10 % loss", 10), ("two hosts, 30 % loss", 30)):
            runs = [solve_split(hosts, args.scenario, overrides=OPTIONS, loss=loss) for _ in range(args.runs)]
            rows[label] = ([r.wall_s for r in runs], [r.solve_s for r in runs],
                           all(same(r.summary, ref) for r in runs), statistics.median(r.dropped for r in runs))
    base = statistics.median(rows["loopback"][1])
    print(f"{args.scenario}, {ref['admm_iterations']} ADMM iterations; medians of {args.runs} runs")
    print(f"{'case':<22} {'command s':>9} {'solve ms':>9} {'penalty ms':>10} {'dropped':>7}  same answer  solve ms per run")
    for label, (walls, solves, ok, dropped) in rows.items():
        med = statistics.median(solves)
        print(f"{label:<22} {statistics.median(walls):>9.2f} {med * 1e3:>9.1f} {(med - base) * 1e3:>10.1f} "
              f"{dropped:>7.0f}  {'yes' if ok else 'NO':>11}  {', '.join(f'{s * 1e3:.0f}' for s in solves)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
