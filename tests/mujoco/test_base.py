"""The MuJoCo diff-drive base (lca_ros/mujoco/base.py, sim/models/diffdrive.xml), pure: no ROS.

A commanded (v, omega) below the torque limit on flat ground is what the chassis does (v to 1 %
once the motors have settled; the yaw rate to 2 %: turning in place scrubs the tires); the
encoders' dead reckoning is the truth while the wheels roll (1 cm over 3 m) and drifts when they
slip (low friction); a torque limit that binds caps the acceleration at what the limit allows
(2 T / (r m)); a model without the names the base needs is refused, naming them.
"""

from __future__ import annotations

import numpy as np
import pytest

from lca_ros.mujoco import base
from lca_ros.scenarios.data import sim_dir

MODEL = sim_dir() / "models" / "diffdrive.xml"


def test_the_kinematics_come_from_the_model():
    b = base.DiffDriveBase(MODEL)
    assert b.radius == pytest.approx(0.05) and b.track == pytest.approx(0.25)
    w_l, w_r = base.wheel_speeds(1.0, 2.0, b.radius, b.track)
    assert (w_l, w_r) == pytest.approx((15.0, 25.0))  # (v -+ omega b / 2) / r


@pytest.mark.parametrize("cmd", [(0.5, 0.0), (0.8, 0.6), (0.0, -1.0)])
def test_the_chassis_follows_a_command_below_the_torque_limit(cmd):
    b = base.DiffDriveBase(MODEL, (0.3, -0.2, 1.0))
    b.command(*cmd)
    b.step(1.5)  # the motors settle
    before = b.pose()
    b.step(0.5)
    after = b.pose()
    v, w = np.hypot(*(after - before)[:2]) / 0.5, (after - before)[2] / 0.5  # (the contacts jitter: an average)
    assert v == pytest.approx(abs(cmd[0]), abs=0.01 * max(1.0, abs(cmd[0])))
    assert w == pytest.approx(cmd[1], abs=0.02 * max(1.0, abs(cmd[1])))  # turning in place scrubs the tires: 1 %
    assert b.twist() == pytest.approx(cmd, abs=0.05)  # the odometry's twist: the chassis' velocity now


def _drift(friction=None, cmd=(1.5, 0.3), seconds=2.0):
    b = base.DiffDriveBase(MODEL, (0.0, 0.0, 0.64), friction=friction)  # (pyramidal cones: 0.2 rad off from here)
    b.command(*cmd)
    b.step(seconds)
    return b, b.encoders.pose - b.pose()


def test_the_encoders_are_the_truth_while_the_wheels_roll_and_drift_when_they_slip():
    b, e = _drift()
    assert np.hypot(*b.pose()[:2]) > 2.5  # it went about 3 m
    assert np.hypot(*e[:2]) < 0.01 and abs(e[2]) < 0.01
    _, slip = _drift(friction=0.05)  # ice: the wheels spin up faster than the tires can push
    assert np.hypot(*slip[:2]) > 0.3  # the encoders think it went much further than it did


def test_a_binding_torque_limit_caps_the_acceleration():
    limit = 0.1  # N m per wheel: 2 T / r = 4 N on a 4.65 kg base
    b = base.DiffDriveBase(MODEL, torque_limit=limit)
    mass = float(b.model.body_subtreemass[b.chassis])
    b.command(2.0, 0.0)
    b.step(0.5)
    v, _ = b.twist()
    assert np.allclose(np.abs(b.joint_state()[3]), limit)  # both motors at the limit
    cap = 2 * limit / b.radius / mass  # m/s^2 (the wheels' own inertia takes a little of it)
    assert 0.8 * cap * 0.5 < v <= cap * 0.5
    free = base.DiffDriveBase(MODEL)  # the model's 0.4 N m: four times as fast
    free.command(2.0, 0.0)
    free.step(0.5)
    assert free.twist()[0] > 3 * v


def test_the_pose_starts_where_it_is_put():
    b = base.DiffDriveBase(MODEL, (1.0, -2.0, -2.5))
    np.testing.assert_allclose(b.pose(), [1.0, -2.0, -2.5], atol=1e-4)
    np.testing.assert_allclose(b.encoders.pose, b.pose(), atol=0)


def test_a_model_missing_or_without_the_names_is_refused_naming_them(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        base.DiffDriveBase(tmp_path / "nope.xml")
    bad = tmp_path / "bad.xml"
    bad.write_text(MODEL.read_text().replace('"right_wheel"', '"rw"').replace('name="left_motor"', 'name="lm"'))
    with pytest.raises(ValueError, match=r"lacks joint 'right_wheel', actuator 'left_motor'"):
        base.DiffDriveBase(bad)
    bad.write_text("<mujoco><worldbody><geom type='nope'/></worldbody></mujoco>")
    with pytest.raises(ValueError, match="does not load"):
        base.DiffDriveBase(bad)
    bad.write_text(MODEL.read_text().replace('<velocity name="left_motor"', '<motor name="left_motor"')
                   .replace('kv="1" forcerange="-0.4 0.4"/>\n    <velocity name="right', 'forcerange="-1 1"/>\n    '
                            '<velocity name="right'))
    with pytest.raises(ValueError, match="'left_motor' is not a velocity actuator"):
        base.DiffDriveBase(bad)


def test_a_step_must_be_whole_physics_steps():
    b = base.DiffDriveBase(MODEL)
    assert b.steps(0.1) == 50
    with pytest.raises(ValueError, match="not a whole number"):
        b.steps(0.0031)


def test_a_state_that_goes_non_finite_is_said_not_reset():
    b = base.DiffDriveBase(MODEL)
    b.step(0.1)
    b.data.qvel[0] = np.inf  # (MuJoCo would reset its data to the start and go on)
    with pytest.raises(FloatingPointError, match=r"went non-finite at t = 0.102 s \(mjWARN_BADQVEL\)"):
        b.step(0.1)


def test_the_studys_map_is_the_base_and_restarts_it_at_a_new_start():
    step = base.BaseStepper(MODEL, 0.1, gain=1.0)
    ref = base.DiffDriveBase(MODEL, (0.0, 0.0, 0.5))
    x = np.array([0.0, 0.0, 0.5])
    for _ in range(5):
        x = step(x, (0.8, 0.3))
        ref.command(0.8, 0.3)
        ref.step(0.1)
    np.testing.assert_allclose(x, ref.pose(), atol=1e-12)  # the same physics, its velocities kept between calls
    nudged = step(x + [0.01, 0.0, 0.0], (0.8, 0.3))  # noise: the pose moved, still moving
    assert np.hypot(*(nudged - x)[:2]) > 0.05
    x = step(np.array([5.0, 5.0, 0.0]), (0.0, 0.0))  # a new start: at rest there
    np.testing.assert_allclose(x, [5.0, 5.0, 0.0], atol=1e-4)
    half = base.BaseStepper(MODEL, 0.1, gain=0.5)  # the study's mismatch: a gain on the command
    y = np.zeros(3)
    for _ in range(15):
        y = half(y, (1.0, 0.0))
    assert 0.6 < y[0] < 0.75  # 0.5 m/s for 1.5 s, less the spin-up


def test_the_studys_base_row_is_the_base_with_the_factor_as_a_gain_on_its_command(monkeypatch):
    """``unicycle-base@diffdrive.xml``'s plant at factor 1.2 is a fresh base per run stepped ``dt`` with
    ``1.2 u``; a mismatch other than the input gain is refused."""
    from lca_ros import api
    from lca_ros.experiments import closed_loop as study

    p = api.resolve("unicycle-base", 0, 0).problem
    step = study.plant_step("unicycle-base@diffdrive.xml", p, 1.2)
    assert isinstance(step, base.BaseStepper) and step.gain == 1.2 and step.path == MODEL and step.dt == p.dt
    ref = base.DiffDriveBase(MODEL, p.x0)
    x = np.asarray(p.x0, dtype=float)
    for _ in range(3):
        x = step(x, (0.5, 0.4))
        ref.command(0.6, 0.48)
        ref.step(p.dt)
    np.testing.assert_allclose(x, ref.pose(), atol=1e-12)
    step.reset()  # a new run: a fresh base at rest even where the last one stood
    y = step(x, (0.0, 0.0))
    np.testing.assert_allclose(y, x, atol=1e-4)
    assert set(study.MUJOCO_SYSTEMS) <= set(study.SYSTEMS) and not set(study.MUJOCO_SYSTEMS) & set(study.GRAPH_SYSTEMS)
    monkeypatch.setitem(study.SCALED_PARAMS, "unicycle-base", ("v_max",))  # (a parameter the base has no use for)
    with pytest.raises(ValueError, match=r"base's mismatch is a gain on its command \(u_gain\), not \['v_max'\]"):
        study.plant_step("unicycle-base@diffdrive.xml", p, 1.1)


def test_shrinking_mpc_on_the_base_holds_the_corridor_at_the_default_margin():
    """unicycle-base-corridor from ic 0 (inside the corridor), the study's shrinking MPC on the base: the plan
    rides the corridor's edge and the base's lag takes it out at margin 0 (5 steps, by up to 0.10 m); at the
    default margin, the largest deviation from the plan measured so far (0.15 m: the base's errors add up over
    the steps between re-solves, it carries a velocity the model does not), and at twice it, no step leaves the
    corridor and the goal is reached (docs/mujoco.md)."""
    from lca_ros import api
    from lca_ros.core.plant import hold_steps
    from lca_ros.experiments import closed_loop as study

    spec = api.resolve("unicycle-base-corridor", 0, 0)
    p, nominal = spec.problem, api.solve(spec)
    step = study.plant_step("unicycle-base@diffdrive.xml", p, 1.0)
    assert study.MPC_MARGIN == 1.0  # the plant's default
    out = {}
    for margin in (0.0, study.MPC_MARGIN, 2.0):
        xf, violations, resolves = study.run_law(p, spec.options, nominal, "mpc", step, 0.0, np.random.default_rng(0),
                                                 hold_steps(study.HOLD_S, p.dt), margin=margin)
        out[margin] = (violations, p.terminal_error(xf))
        assert resolves == 9 and out[margin][1] < 0.15, (margin, out)
    assert out[0.0][0] >= 3 and out[1.0][0] == 0 and out[2.0][0] == 0, out
