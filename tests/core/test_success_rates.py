"""The success rates docs/results.md reports, on the seeded initial states (seed 0) of the study,
solved one start at a time (the study batches its ADMM rows: this also holds the batched rows to
single solves).

Success is the paper's: the executed rollout's final state within 0.5 of the goal (``api.summary``).
The reported rates are those of the committed result file the page is generated from
(``docs/paper_results.json``); the band: exact on x86-64 AVX2, the file's instruction
set; one start of 20 (5 points) elsewhere, where a start's rounding may flip its outcome.
"""

from pathlib import Path

import numpy as np
import pytest

from lca_ros import api
from lca_ros.experiments import published

ROOT = Path(__file__).resolve().parents[2]
DATA = published.load(ROOT / published.RESULTS_FILE)
BAND = 0.0 if published.same_isa_as_the_file() else 1 / 20


def rates(name: str, n: int, method: str = "admm"):
    conv, succ = [], []
    for ic in range(n):
        spec = api.resolve(name, ic=ic, seed=0)
        s = api.summary(spec, api.solve(spec, method))
        conv.append(s["converged"])
        succ.append(s["success"])
    return np.mean(conv), np.mean(succ)


def reported(experiment: str, label: str) -> tuple[float, float]:
    row = {r["method"]: r for r in DATA["experiments"][experiment]["rows"]}[label]
    assert row["n_ics"] == 20
    return row["converged_rate"], row["success_rate"]


@pytest.mark.slow
@pytest.mark.parametrize("name,experiment,label", [
    ("unicycle", "unicycle", "Ours"),
    ("unicycle-loworder", "unicycle", "Ours (low order)"),
    ("unicycle-corridor", "unicycle", "Ours (corridor)"),
    ("quadrotor", "quadrotor", "Ours"),
    ("cartpole-rk4", "cartpole", "Ours (rk4)"),
    ("cartpole", "cartpole", "Ours"),  # the authors' model: docs/results.md reports 15 % (3 of 20)
])
def test_admm_success_and_convergence_rates_are_the_reported_ones(name, experiment, label):
    conv, succ = rates(name, 20)
    want_conv, want_succ = reported(experiment, label)
    assert abs(succ - want_succ) <= BAND + 1e-12, (name, succ, want_succ, BAND)
    assert abs(conv - want_conv) <= BAND + 1e-12, (name, conv, want_conv, BAND)


def test_second_process_finds_the_compiled_solver_in_the_persistent_cache(tmp_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "LCA_ROS_JAX_CACHE": str(tmp_path / "jax")}
    out = subprocess.run([sys.executable, "-m", "lca_ros", "solve", "unicycle", "--json"], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    entries = list((tmp_path / "jax").iterdir())
    assert entries, "the first process wrote nothing to the compile cache"
    out = subprocess.run([sys.executable, "-m", "lca_ros", "solve", "unicycle", "--ic", "3", "--json"], env=env,
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0
    assert sorted(p.name for p in (tmp_path / "jax").iterdir()) == sorted(p.name for p in entries)  # all hits
