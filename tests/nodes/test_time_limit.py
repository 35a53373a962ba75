"""Issue 29, item 4: every launch has a default wall-clock limit after start-up, derived from its
problem (horizon, MPC steps, plant rate, node_timeout), after which it exits 1 saying so: a graph
that looks busy forever (forged states without a key; here a solve that never ends) cannot hang."""

from __future__ import annotations

import re
import time
from dataclasses import replace

import pytest

from lca_ros.api.launcher import preflight, time_limit
from lca_ros.graph.topics import NODES


def test_the_default_limit_follows_the_problem():
    """Twice the closed loop (its steps at plant_rate_hz) plus ten node_timeouts, plus two per
    re-solve with mpc_lockstep; each term moves it. (A launch's: ``preflight``'s ``time_limit``.)"""
    plan = preflight("unicycle", 0, 0, {}, False, NODES, None, None)
    p, s = plan.spec.problem, plan.plant
    base, how = plan.time_limit
    n = p.N  # the horizon: one plan's steps
    assert (base, how) == time_limit(p, s, False, 30.0) and f"2 x {n} steps x 0.02 s" in how
    assert base == pytest.approx(2 * n / 50.0 + 10 * 30.0) and "node_timeout 30 s" in how
    assert time_limit(p, s, False, 3.0)[0] == pytest.approx(2 * n / 50.0 + 30.0)
    assert time_limit(p, replace(s, plant_rate_hz=5.0), False, 30.0)[0] == pytest.approx(2 * n / 5.0 + 300.0)
    receding = replace(s, mpc_mode="receding", mpc_steps=1500)
    assert time_limit(p, receding, True, 5.0)[0] == pytest.approx(2 * 1500 / 50.0 + 50.0)
    lockstep = replace(s, mpc_mode="receding", mpc_steps=100, mpc_every=5, mpc_lockstep=True)
    assert time_limit(p, lockstep, True, 1.0)[0] == pytest.approx(2 * 100 / 50.0 + 1.0 * (10 + 2 * 20))


@pytest.mark.graph
@pytest.mark.timeout(300)
def test_a_launch_past_its_default_limit_exits_1_saying_so(run_cli):
    """A solve that never ends (a tolerance no residual reaches, no iteration cap, no stall rule)
    makes progress every iteration, so no node is lost and nothing is silent: the default limit
    (here 2 x 20 steps at 50 Hz + 10 x 1.5 s = 15.8 s) ends it, exit 1, the limit and its
    derivation named."""
    t0 = time.monotonic()
    out = run_cli("launch", "unicycle", "--quiet", "--set", "node_timeout=1.5", "--set", "tol=1e-300",
                  "--set", "max_iters=100000000", "--set", "stall_iters=0", "--set", "rho=0.01", "--set",
                  "balance_rho=false", timeout=240)
    elapsed = time.monotonic() - t0
    assert out.returncode == 1, out.stderr[-3000:]
    m = re.search(r"the graph did not finish within its time limit of ([\d.]+) s after start-up \(derived from "
                  r"its problem: 2 x (\d+) steps", out.stderr)
    assert m, out.stderr[-3000:]
    limit = float(m.group(1))
    assert limit == pytest.approx(2 * int(m.group(2)) / 50.0 + 15.0)
    assert elapsed > limit, elapsed
