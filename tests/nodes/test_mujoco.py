"""MuJoCo as the plant, through the node graph (issue 31): ``lca-ros launch cartpole-rk4 --set
plant_integrator=mujoco`` executes the plan on MuJoCo; its closed-loop states equal those of the RK4 plant on
the same plan (the in-process loop the rk4 plant node runs: tests/mujoco) to 1e-6 over the whole run, and
``--render`` draws the run to a GIF afterwards, one frame per state."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core.mpc import PlantLoop
from lca_ros.scenarios import plant_settings

pytestmark = [pytest.mark.graph, pytest.mark.timeout(400)]


def test_the_mujoco_plant_runs_the_rk4_plants_closed_loop_and_renders_it(run_cli, tmp_path):
    gif = tmp_path / "run.gif"
    out = run_cli("launch", "cartpole-rk4", "--quiet", "--json", "--set", "plant_integrator=mujoco", "--render",
                  str(gif), timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    s = json.loads(out.stdout)
    cl = s["closed_loop"]
    assert cl["stop_reason"] == "finished" and cl["success"], cl
    spec = api.resolve("cartpole-rk4", 0, 0, overrides={"fused": False})  # the graph's arithmetic
    res = api.solve(spec)
    assert np.max(np.abs(np.asarray(s["u"]) - res.u)) < 1e-9  # the same plan
    loop = PlantLoop(spec.problem, plant_settings())  # the rk4 plant node's loop
    loop.ask()
    loop.adopt(res.x, res.u, res.gains, res.r)
    rk4 = []
    while (step := loop.tick()) is not None:
        rk4.append(step.x)
    mujoco = np.asarray(cl["x"], dtype=float)
    assert mujoco.shape == (spec.problem.N, 4) == np.shape(rk4)
    assert np.max(np.abs(mujoco - np.asarray(rk4))) < 1e-6
    from PIL import Image

    with Image.open(gif) as im:
        assert im.n_frames == spec.problem.N + 1 and im.size == (320, 240)
    assert f"rendered {spec.problem.N + 1} frames to {gif}" in out.stderr
