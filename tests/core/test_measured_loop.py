"""The robot interface's pure parts: the command's clamp, the pose's heading, the measured loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core.mpc import PlantLoop
from lca_ros.core.plant import make_step
from lca_ros.core.problem import InputBox
from lca_ros.core.robot import MeasuredLoop, check_robot_problem, clamp_command, state_from_pose, yaw_quaternion
from lca_ros.scenarios import plant_settings


def test_a_command_never_leaves_the_input_box_and_a_non_finite_one_is_zero():
    box = InputBox(lower=np.array([-0.5, -1.0]), upper=np.array([0.5, np.inf]))
    assert clamp_command([3.0, -4.0], box) == (0.5, -1.0)
    assert clamp_command([-0.2, 7.0], box) == (-0.2, 7.0)
    assert clamp_command([np.nan, 0.3], box) == (0.0, 0.0)
    assert clamp_command([np.inf, 0.3], None) == (0.0, 0.0)
    assert clamp_command([9.0, -9.0], None) == (9.0, -9.0)


@pytest.mark.parametrize("theta", [0.0, 0.7, -3.0, math.pi - 1e-9, 4.0, -7.5, 20.0])
def test_the_heading_comes_back_from_the_quaternion_on_the_turn_nearest_the_last(theta):
    q = yaw_quaternion(theta)
    x = state_from_pose(1.5, -2.0, *q, previous_theta=theta + 0.3)
    assert x[:2].tolist() == [1.5, -2.0]
    assert x[2] == pytest.approx(theta, abs=1e-12)
    wrapped = state_from_pose(0.0, 0.0, *q)  # without a previous heading: in (-pi, pi]
    assert -math.pi <= wrapped[2] <= math.pi
    assert math.remainder(wrapped[2] - theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_only_a_unicycle_drives_a_robot():
    check_robot_problem(api.resolve("unicycle-corridor", 0, 0).problem)
    with pytest.raises(ValueError, match="unicycle problem"):
        check_robot_problem(api.resolve("cartpole", 0, 0).problem)


def test_the_measured_loop_is_the_built_in_plants_when_it_measures_the_true_state():
    """Measured by the plant's own step (the lockstep robot), the loop's run is the built-in one's."""
    spec = api.resolve("unicycle", 0, 0)
    p, settings = spec.problem, plant_settings()
    sol = api.solve(spec)
    plan = (sol.x, sol.u, sol.gains, sol.r)

    def run(measured: bool):
        loop = PlantLoop(p, settings)
        robot, true_step = (MeasuredLoop(loop), make_step(p, "rk4", 10)) if measured else (None, None)
        loop.ask()
        loop.adopt(*plan)
        states = []
        while not loop.done:
            if robot is None:
                states.append(loop.tick().x)
            else:
                x = loop.x
                robot.command()
                states.append(robot.measure(true_step(x, robot.u)).x)
        return np.array(states), loop.summary()

    (xs, ours), (xs_sim, sim) = run(True), run(False)
    assert xs.shape == (p.N, 3)
    np.testing.assert_allclose(xs, xs_sim, rtol=0, atol=1e-12)
    for k in ("terminal_error", "rms_tracking_error", "max_violation"):
        assert ours[k] == pytest.approx(sim[k], rel=0, abs=1e-12), k
    assert ours["success"] and ours["steps"] == sim["steps"] == p.N
    # the prediction alone is not the true state: the measurement is what the loop ran on
    loop = PlantLoop(p, settings)
    robot = MeasuredLoop(loop)
    loop.ask()
    loop.adopt(*plan)
    robot.command()
    assert np.linalg.norm(loop.x - xs_sim[0]) > 1e-6


def test_the_measured_loop_measures_the_robots_model_error_not_its_prediction():
    """mpc_margin > 0: the model error is the measured state against the plan's state of its step (the built-in
    loop's on the same plant), not the prediction the loop's tick stood in with (its deviation from the plan is
    the model's own, not the robot's)."""
    spec = api.resolve("unicycle-corridor", 0, 0)
    p, settings = spec.problem, plant_settings()
    assert settings.mpc_margin > 0
    sol = api.solve(spec)
    true_step = make_step(p, "rk4", 10)
    errors = {}
    for measured in (True, False):
        loop = PlantLoop(p, settings, stepper=true_step)
        robot = MeasuredLoop(loop) if measured else None
        loop.ask()
        loop.adopt(sol.x, sol.u, sol.gains, sol.r)
        while not loop.done:
            if robot is None:
                loop.tick()
            else:
                x = loop.x
                robot.command()
                robot.measure(true_step(x, robot.u))
        errors[measured] = loop.summary()["model_error"]
    assert errors[False] > 0.01  # (the RK4 plant against the Euler model, under one plan: no re-solve)
    assert errors[True] == pytest.approx(errors[False], rel=0, abs=1e-12)


def test_the_measured_loop_counts_the_odometry_against_the_plan_and_not_its_own_prediction():
    """A robot whose odometry puts it on the plan's positions with its heading 0.3 rad off: along the corridor's
    normals (x, y) it never deviates, so its model error is 0; the loop's tick stands in with the model's step
    from that heading, off the plan's positions, which is not counted."""
    spec = api.resolve("unicycle-corridor", 0, 0)
    p, settings = spec.problem, plant_settings()
    sol = api.solve(spec)
    loop = PlantLoop(p, settings)
    robot = MeasuredLoop(loop)
    loop.ask()
    loop.adopt(sol.x, sol.u, sol.gains, sol.r)
    off = 0.0
    while not loop.done:
        step = robot.command()
        predicted = step.x.copy()
        on_plan = np.asarray(sol.x[min(step.t, p.N)], dtype=float) + [0.0, 0.0, 0.3]
        off = max(off, float(np.max(np.abs((predicted - on_plan)[:2]))))
        robot.measure(on_plan)
    assert off > 0.01  # the prediction left the plan's positions
    assert loop.summary()["model_error"] == 0.0
