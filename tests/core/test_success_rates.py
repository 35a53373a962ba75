"""The success rates the project promises, on the seeded initial states (seed 0) of the study.

Success is the paper's: the executed rollout's final state within 0.5 of the goal (``api.summary``).
"""

import numpy as np
import pytest

from lca_ros import api


def rates(name: str, n: int, method: str = "admm"):
    conv, succ = [], []
    for ic in range(n):
        spec = api.resolve(name, ic=ic, seed=0)
        s = api.summary(spec, api.solve(spec, method))
        conv.append(s["converged"])
        succ.append(s["success"])
    return np.mean(conv), np.mean(succ)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["unicycle", "unicycle-loworder", "unicycle-corridor", "quadrotor"])
def test_admm_reaches_the_goal_from_all_20_starts(name):
    conv, succ = rates(name, 20)
    assert succ == 1.0
    assert conv == 1.0


@pytest.mark.slow
def test_cartpole_rk4_swings_up_from_all_20_starts():
    conv, succ = rates("cartpole-rk4", 20)
    assert succ == 1.0 and conv == 1.0


@pytest.mark.slow
def test_authors_cartpole_converges_everywhere_and_reaches_the_goal_as_often_as_their_code():
    """Their ADMM reaches the goal on 1 to 4 of 20 starts (measured by the team)."""
    conv, succ = rates("cartpole", 20)
    assert conv == 1.0
    assert succ >= 1 / 20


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
