"""MuJoCo as the plant (lca_ros.mujoco.plant), in process: the nominal MJCF cart-pole is the project's RK4
plant (an independent integrator of the same physics: eq. 20 written as MJCF, stepped by MuJoCo's RK4), its
mismatch scales the model as the RK4 plant scales the parameters, the model file's own timestep and integrator
are overridden and said, and a state MuJoCo cannot integrate ends the run at its step."""

from __future__ import annotations

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core.mpc import PlantLoop
from lca_ros.core.plant import make_step
from lca_ros.mujoco.plant import MujocoStepper
from lca_ros.nodes.plant import plant_stepper
from lca_ros.scenarios import plant_settings
from lca_ros.scenarios.data import sim_dir


@pytest.fixture(scope="module")
def cartpole():
    spec = api.resolve("cartpole-rk4", 0, 0)
    return spec, api.solve(spec)


def test_one_step_is_the_rk4_plant_to_rounding(cartpole):
    """Random states and inputs over the whole input map (tanh saturating): one plant step, 10 sub-steps."""
    p = cartpole[0].problem
    rk4, mj = make_step(p, "rk4", 10), MujocoStepper(p, None, 10)
    rng = np.random.default_rng(0)
    for _ in range(50):
        x, u = rng.normal(size=4) * [1, 3, 2, 5], rng.normal(size=1) * 3
        np.testing.assert_allclose(mj(x, u), rk4(x, u), rtol=0, atol=1e-12)


def _states(problem, result, settings, stepper=None) -> np.ndarray:
    loop = PlantLoop(problem, settings, stepper=stepper)
    loop.ask()
    loop.adopt(result.x, result.u, result.gains, result.r)
    out = []
    while (step := loop.tick()) is not None:
        out.append(step.x)
        if step.done:
            break
    return np.array(out)


@pytest.mark.parametrize("mismatch", [{}, {"m_p": 1.2, "l": 0.9, "m_c": 0.8, "g": 1.05, "force_limit": 0.9,
                                           "u_gain": 1.1}], ids=["nominal", "mismatch"])
def test_closed_loop_equals_the_rk4_plant(cartpole, mismatch):
    """The plant's loop (the swing-up's plan and its 2DOF law) on MuJoCo and on the
    RK4 plant, same settings: every state within 1e-6."""
    spec, res = cartpole
    rk4 = _states(spec.problem, res, plant_settings({"mismatch": mismatch}))
    s = plant_settings({"mismatch": mismatch, "plant_integrator": "mujoco"})
    mj = _states(spec.problem, res, s, plant_stepper(spec.problem, s))
    assert rk4.shape == mj.shape == (spec.problem.N, 4)  # (without --mpc: one plan, N steps)
    assert np.max(np.abs(mj - rk4)) < 1e-6
    if not mismatch:
        assert spec.problem.terminal_error(mj[-1]) < spec.problem.success_radius


def test_the_model_files_timestep_and_integrator_are_overridden_and_said(cartpole, tmp_path):
    text = (sim_dir() / "models" / "cartpole.xml").read_text()
    text = text.replace('timestep="0.01" integrator="RK4"', 'timestep="0.002" integrator="Euler"')
    (tmp_path / "euler.xml").write_text(text)
    p = cartpole[0].problem
    mj = MujocoStepper(p, str(tmp_path / "euler.xml"), 5)
    assert mj.notes == ["euler.xml: timestep 0.002 -> 0.02 s (dt / plant_substeps)",
                        "euler.xml: integrator mjINT_EULER -> mjINT_RK4"]
    x, u = np.array([0.1, 0.3, 0.2, -0.1]), np.array([0.7])
    np.testing.assert_allclose(mj(x, u), make_step(p, "rk4", 5)(x, u), rtol=0, atol=1e-12)


def test_our_physical_model_differs_from_the_nominal_one(cartpole):
    """cartpole-physical.xml (a distributed-mass pole, damping, friction, a force limit): a mismatch model, its
    step measurably off the nominal one; with zero velocity and no input it still hangs at rest."""
    p = cartpole[0].problem
    nominal, physical = MujocoStepper(p, None, 10), MujocoStepper(p, "cartpole-physical.xml", 10)
    x, u = np.array([0.0, 0.5, 0.5, 1.0]), np.array([1.0])
    assert np.max(np.abs(physical(x, u) - nominal(x, u))) > 1e-2
    np.testing.assert_allclose(physical(np.zeros(4), np.zeros(1)), np.zeros(4), atol=1e-12)


def test_a_state_mujoco_cannot_integrate_ends_the_run_at_its_step(cartpole):
    """A force of 1e200 N (mismatch force_limit): MuJoCo's check fails at the first step (where it would zero the
    control and go on); the loop stops there, stop_reason non_finite, MuJoCo's warning kept. A state past
    MuJoCo's range is not integrated either (it would reset the data: auto-reset is off)."""
    spec, res = cartpole
    s = plant_settings({"mismatch": {"force_limit": 1e200}, "plant_integrator": "mujoco"})
    stepper = plant_stepper(spec.problem, s)
    loop = PlantLoop(spec.problem, s, stepper=stepper)
    loop.ask()
    loop.adopt(res.x, res.u, res.gains, res.r)
    step = loop.tick()
    assert step.done and step.non_finite and step.t == 1
    summary = loop.summary()
    assert summary["stop_reason"] == "non_finite" and summary["non_finite"]["step"] == 1
    assert summary["non_finite"]["last_finite_state"] == list(spec.problem.x0)
    assert stepper.warning == "mjWARN_BADCTRL"
    huge = MujocoStepper(spec.problem)
    assert np.all(np.isnan(huge(np.array([0.0, 0.0, 1e300, 1e300]), np.zeros(1))))
    assert "mjWARN_BADQVEL" in huge.warning and np.all(huge.data.qvel != 0)  # (not reset to rest)


def test_a_system_without_a_binding_is_refused():
    p = api.resolve("unicycle", 0, 0).problem
    with pytest.raises(ValueError, match="unicycle's system has no MuJoCo model binding"):
        MujocoStepper(p, "cartpole.xml")


def test_the_closed_loop_studys_mujoco_rows_step_mujoco_with_the_mismatch_on_the_model(cartpole):
    """``cartpole-rk4@cartpole.xml``'s plant at factor 1.1 is MuJoCo with the model's masses and length
    scaled, equal to the RK4 plant with the parameters scaled; the physical model's rows are another plant."""
    from lca_ros.experiments import closed_loop as study

    p = cartpole[0].problem
    x, u = np.array([0.1, 2.0, 0.5, -1.0]), np.array([1.5])
    mj = study.plant_step("cartpole-rk4@cartpole.xml", p, 1.1)
    assert isinstance(mj, MujocoStepper) and mj.path.name == "cartpole.xml"
    rk4 = make_step(p, "rk4", study.PLANT_SUBSTEPS, study.mismatch_for("cartpole-rk4", 1.1))
    np.testing.assert_allclose(mj(x, u), rk4(x, u), rtol=0, atol=1e-9)
    physical = study.plant_step("cartpole-rk4@cartpole-physical.xml", p, 1.0)
    assert np.max(np.abs(physical(x, u) - make_step(p, "rk4", 10)(x, u))) > 1e-3
    assert set(study.MUJOCO_SYSTEMS) <= set(study.SYSTEMS) and not set(study.MUJOCO_SYSTEMS) & set(study.GRAPH_SYSTEMS)
