"""The simulation side as data: ``sim/`` is the one source of the scenarios, experiments and plant
defaults; a user's copy of a scenario file is that scenario; a built wheel carries ``sim/``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from lca_ros import api, scenarios
from lca_ros.scenarios import data, schema

ROOT = Path(__file__).resolve().parents[1]
SIM = ROOT / "sim"


def test_every_builtin_is_a_file_of_sim():
    files = sorted(p.stem for p in (SIM / "scenarios").glob("*.yaml"))
    assert sorted(scenarios.SCENARIOS) == files
    assert data.sim_dir() == SIM  # the editable install reads the clone's sim/


@pytest.mark.parametrize("name", ["unicycle-corridor", "cartpole-rk4", "quadrotor-loworder", "linear2d-noise"])
def test_a_copied_scenario_file_is_that_scenario(tmp_path, name):
    """``cp sim/scenarios/NAME.yaml my.yaml``: the same problem, options and seeded starts."""
    mine = tmp_path / "my.yaml"
    shutil.copy(SIM / "scenarios" / f"{name}.yaml", mine)
    for ic in (0, 3):
        a, b = api.resolve(name, ic=ic), api.resolve(str(mine), ic=ic)
        assert np.array_equal(a.problem.x0, b.problem.x0)
        assert a.options == b.options
        for f in ("Q", "goal_ref", "R", "u_ref", "C", "goal"):
            assert np.array_equal(getattr(a.problem, f), getattr(b.problem, f)), f
        assert [c.steps for c in a.problem.state_constraints] == [c.steps for c in b.problem.state_constraints]


def test_steps_follow_the_horizon():
    """The corridor is written ``[1, N/2]``, ``[N/2 + 1, N]``: ``--set horizon=31`` moves it."""
    for N in (20, 31):
        p = api.resolve("unicycle-corridor", overrides={"horizon": N}).problem
        first, second = p.state_constraints
        assert first.steps == tuple(range(1, N // 2 + 1)) and second.steps == tuple(range(N // 2 + 1, N + 1))
    assert schema.step_index("N/2 + 1", 31) == 16 and schema.step_index(7, 31) == 7
    with pytest.raises(ValueError, match="expression in N"):
        schema.step_index("__import__('os')", 20)


def test_the_corridor_rows_are_those_of_the_file():
    d = yaml.safe_load((SIM / "scenarios" / "unicycle-corridor.yaml").read_text())
    p = scenarios.get("unicycle-corridor").build()
    for con, spec in zip(p.state_constraints, d["constraints"]["bounds"]):
        e = np.eye(p.q)[spec["axis"]]
        assert np.array_equal(con.G, np.stack([e, -e])) and np.array_equal(con.h, [spec["upper"], -spec["lower"]])
        assert con.name == spec["name"]


def test_plant_defaults_come_from_sim():
    import dataclasses

    from lca_ros.core.plant import PlantSettings
    from lca_ros.scenarios.data import plant_defaults, plant_settings

    on_disk = yaml.safe_load((SIM / "plant.yaml").read_text())
    assert plant_defaults() == on_disk == dataclasses.asdict(plant_settings())
    assert set(on_disk) == {f.name for f in dataclasses.fields(PlantSettings)}


def test_experiments_come_from_sim():
    from lca_ros.experiments import paper, studies

    d = yaml.safe_load((SIM / "experiments.yaml").read_text())
    assert studies.NAMES == tuple(d["experiments"])
    for name, e in d["experiments"].items():
        own = [r for r in studies.EXPERIMENTS[name].rows if not r.label.endswith(paper.VARIANT_SUFFIX)]
        assert [(r.label, r.scenario, r.method) for r in own] == \
            [(r["label"], r["scenario"], r.get("method", "admm")) for r in e["rows"]]
        for label, cell in (e.get("paper") or {}).items():
            assert paper.paper_row(name, label) == tuple(cell)


def test_a_bad_scenario_file_is_named(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("system: bicycle\nhorizon: 10\n")
    with pytest.raises(api.InputError, match="unknown system 'bicycle'"):
        api.resolve(str(f))
    f.write_text("system: unicycle\nhorizon: 10\nconstraints: {bounds: [{axis: 0, upper: 1, steps: [1, N/0]}]}\n")
    with pytest.raises(api.InputError, match="expression in N"):
        api.resolve(str(f))


@pytest.mark.timeout(600)
def test_a_built_wheel_carries_sim(tmp_path):
    """``pip wheel .`` (non-editable) packs ``sim/`` as ``lca_ros/_sim``; installed from that wheel
    (outside the clone), lca_ros reads its scenarios from there and solves."""
    env = {**os.environ, "LCA_ROS_SKIP_MSGS": "1"}  # the interfaces are not what this test is about
    wheels, target = tmp_path / "wheels", tmp_path / "site"
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                          "-w", str(wheels), str(ROOT)], env=env, capture_output=True, text=True, timeout=540)
    assert out.returncode == 0, out.stderr[-2000:]
    wheel = next(wheels.glob("lca_ros-*.whl"))
    out = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target),
                          str(wheel)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert (target / "lca_ros" / "_sim" / "scenarios" / "unicycle.yaml").is_file()
    assert (target / "lca_ros" / "_sim" / "models" / "cartpole.xml").is_file()  # the MJCF models too
    probe = ("import json, lca_ros, lca_ros.scenarios.data as d, lca_ros.api as api;"
             "s = api.summary(*(lambda sp: (sp, api.solve(sp)))(api.resolve('unicycle', ic=1)));"
             "print(json.dumps({'file': lca_ros.__file__, 'sim': str(d.sim_dir()), 'iters': s['admm_iterations'],"
             " 'x0': s['x0']}))")
    out = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "PYTHONPATH": str(target)})
    assert out.returncode == 0, out.stderr[-2000:]
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["file"].startswith(str(target)) and got["sim"] == str(target / "lca_ros" / "_sim")
    here = api.summary(*(lambda sp: (sp, api.solve(sp)))(api.resolve("unicycle", ic=1)))
    assert got["iters"] == here["admm_iterations"] and np.allclose(got["x0"], here["x0"])
