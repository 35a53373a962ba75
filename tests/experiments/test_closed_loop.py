"""``lca-ros experiment closed-loop``: the closed-loop robustness study (lca_ros.experiments.closed_loop)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core.plant import INPUT_GAIN, make_step
from lca_ros.experiments import closed_loop as cl


def test_a_mismatch_factor_scales_the_physical_parameters_or_the_inputs():
    assert cl.mismatch_for("cartpole-rk4", 1.1) == {"m_c": 1.1, "m_p": 1.1, "l": 1.1}
    assert cl.mismatch_for("quadrotor", 0.8) == {"m": 0.8, "Ixx": 0.8, "Iyy": 0.8, "Izz": 0.8}
    assert cl.mismatch_for("unicycle", 1.2) == {INPUT_GAIN: 1.2} and cl.mismatch_for("linear2d", 1.0) == {}
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ValueError, match="must be > 0"):
            cl.mismatch_for("unicycle", bad)


def test_the_input_gain_scales_what_the_plant_receives():
    p = api.resolve("linear2d").problem
    x, u = np.array([1.0, -1.0]), np.array([0.5, 2.0])
    np.testing.assert_allclose(make_step(p, mismatch={INPUT_GAIN: 1.2})(x, u), p.A @ x + p.B @ (1.2 * u))


def test_mpc_corrects_what_the_2dof_law_leaves_on_the_cart_pole():
    """One start, the nominal RK4 plant: the plan's 2DOF law ends 0.53 from the goal after the
    hold (its plan's final state is off by the cart position), the shrinking MPC within 0.2."""
    spec = api.resolve("cartpole-rk4")
    nominal = api.solve(spec)
    step = make_step(spec.problem, "rk4", cl.PLANT_SUBSTEPS)
    err = {}
    for law in ("2dof", "mpc"):
        xf, _, resolves = cl.run_law(spec.problem, spec.options, nominal, law, step, 0.0, np.random.default_rng(0), 10)
        err[law] = spec.problem.terminal_error(xf)
        assert resolves == (7 if law == "mpc" else 0)
    assert err["mpc"] < 0.2 < spec.problem.success_radius < err["2dof"]


def test_experiment_closed_loop_writes_its_table_rows_and_figure(tmp_path):
    """``--ics 3`` (one start through the graph): every system x law x plant is a row; the
    graph's nominal MPC row is within one start of the in-process one; what the study shows
    holds on these starts: feedforward alone never holds the cart-pole or the quadrotor, the
    shrinking MPC holds every system at the nominal plant (the cart-pole on MuJoCo's nominal model too, and the
    unicycle on the MuJoCo base, where feedforward alone does not)."""
    out = subprocess.run([sys.executable, "-m", "lca_ros", "experiment", "closed-loop", "--ics", "3", "--graph-ics",
                          "1", "--out", str(tmp_path), "--json", "--no-progress"],
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stderr[-2000:]
    rows = json.loads(out.stdout)["rows"]
    inproc = [r for r in rows if r["source"] == "in-process"]
    assert len(inproc) == len(cl.SYSTEMS) * len(cl.LAWS) * len(cl.settings())
    graph = [r for r in rows if r["source"] == "graph"]
    assert sorted(g["system"] for g in graph) == sorted(cl.GRAPH_SYSTEMS)  # (the MuJoCo rows have none)
    assert all(g["within_one_start"] and g["n_ics"] == 1 for g in graph), graph

    def row(system, law, factor=1.0, noise=0.0):
        return next(r for r in inproc if r["system"] == system and r["law"] == law and r["factor"] == factor
                    and r["noise_std"] == noise)

    for system in ("cartpole-rk4", "quadrotor"):
        assert all(row(system, "ff", f)["n_success"] == 0 for f in cl.MISMATCH_FACTORS)
    for system in (*cl.GRAPH_SYSTEMS, "cartpole-rk4@cartpole.xml"):  # (MuJoCo's nominal model: the RK4 plant)
        assert row(system, "mpc")["n_success"] == 3, row(system, "mpc")
    assert row("cartpole-rk4@cartpole-physical.xml", "mpc")["n_ics"] == 3
    base = "unicycle-base@diffdrive.xml"  # the MuJoCo base: every run finite; both feedback laws hold its nominal
    assert all(r["n_non_finite"] == 0 and r["mean_violating_steps"] is None for r in inproc if r["system"] == base)
    assert row(base, "mpc")["n_success"] == row(base, "2dof")["n_success"] == 3 > row(base, "ff")["n_success"]
    corridor = row("unicycle-corridor", "2dof")
    assert corridor["mean_violating_steps"] is not None and row("unicycle", "2dof")["mean_violating_steps"] is None
    assert (tmp_path / "table.md").read_text().count("| cartpole-rk4 |") == 3
    assert json.loads((tmp_path / "results.json").read_text())["rows"] == rows
    assert (tmp_path / "success_vs_mismatch.png").stat().st_size > 10_000
