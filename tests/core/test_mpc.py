"""The plant's closed loop (lca_ros.core.mpc), without DDS: a run that blows up stops there and says
so; lockstep MPC waits for each re-solve and is the closed-loop study's MPC exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core.admm import DualStart, solve_admm
from lca_ros.core.mpc import MPCSchedule, PlantLoop
from lca_ros.core.shrinking import advance, shifted_duals
from lca_ros.core.tighten import tighten
from lca_ros.experiments import closed_loop as study
from lca_ros.scenarios import plant_settings


@pytest.fixture(scope="module")
def unicycle():
    spec = api.resolve("unicycle", 0, 0, overrides={"fused": False})
    return spec, api.solve(spec)


def _run(loop: PlantLoop, solve=None) -> list:
    """Tick to the end; ``solve(ask) -> (x, u, gains, r)`` answers every re-solve at once."""
    steps = []
    while not loop.done:
        ask = loop.due()
        if ask is not None:
            loop.adopt(*solve(ask))
        step = loop.tick()
        if step is None:
            break
        steps.append(step)
    return steps


def test_a_state_that_goes_non_finite_ends_the_run_at_that_step(unicycle):
    spec, res = unicycle
    loop = PlantLoop(spec.problem, plant_settings({"mismatch": {"u_gain": 1e200}}))
    loop.ask()
    loop.adopt(res.x, res.u, res.gains, res.r)
    steps = _run(loop)
    s = loop.summary()
    assert s["stop_reason"] == "non_finite" and s["steps"] == len(steps) < spec.problem.N
    assert steps[-1].done and steps[-1].non_finite and not np.all(np.isfinite(steps[-1].x))
    bad = s["non_finite"]
    assert bad["step"] == len(steps) and np.all(np.isfinite(bad["last_finite_state"]))
    assert bad["last_finite_state"] == steps[-2].x.tolist() if len(steps) > 1 else spec.problem.x0.tolist()
    assert s["success"] is False and not np.isfinite(s["terminal_error"])


def test_a_finite_run_says_it_finished(unicycle):
    spec, res = unicycle
    s = api.closed_loop(spec, res)
    assert s["stop_reason"] == "finished" and s["non_finite"] is None and s["steps"] == spec.problem.N
    assert np.all(np.isfinite(s["x_final"])) and s["success"]


def test_the_schedule_of_a_shrinking_horizon():
    sch = MPCSchedule(N=20, every=5, hold=10, shrinking=True, steps=20)
    assert sch.total() == 30 and sch.last() == 20 and sch.total(task_start=4) == 34
    assert [t for t in range(30) if sch.due(t)] == [0, 5, 10, 15]
    assert [t for t in range(30) if sch.due(t, ahead=5)] == [0, 5, 10]  # a plan must start before N
    assert sch.start_step(12, task_start=4) == 8
    receding = MPCSchedule(N=20, every=5, hold=10, shrinking=False, steps=40)
    assert receding.total() == 40 and receding.start_step(12) == 0 and receding.due(35)


def test_lockstep_mpc_is_the_closed_loop_studys_mpc():
    """In lockstep the plant asks at each boundary for the plan from the state now and waits for
    it; answered by the solver nodes' rule (the problem advanced to the start step and tightened by the
    request's margin, the plan and the duals shifted), its closed loop is the in-process study's MPC law,
    step for step."""
    name = "unicycle-corridor"
    spec = api.resolve(name, 0, 0)
    p = spec.problem
    nominal = solve_admm(p, spec.options)
    opts = dataclasses.replace(spec.options, max_iters=study.MPC_MAX_ITERS)
    hold = study.HOLD_S
    settings = plant_settings({"mpc": True, "mpc_lockstep": True, "mpc_every": study.MPC_EVERY,
                               "mpc_max_iters": study.MPC_MAX_ITERS, "mpc_hold": hold,
                               "plant_substeps": study.PLANT_SUBSTEPS})
    loop = PlantLoop(p, settings)
    loop.ask()
    loop.adopt(nominal.x, nominal.u, nominal.gains, nominal.r)
    duals = {"now": DualStart(nominal.v, nominal.w, nominal.rho)}

    def solve(ask):
        res = solve_admm(tighten(advance(p, ask.start_step, ask.x0), ask.margin),
                         dataclasses.replace(opts, max_iters=ask.max_iterations),
                         u_init=ask.u_init, dual_start=shifted_duals(duals["now"], ask.shift))
        duals["now"] = DualStart(res.v, res.w, res.rho)
        return res.x, res.u, res.gains, res.r

    steps = _run(loop, solve)
    x_study, _, resolves = study.run_law(p, spec.options, nominal, "mpc", loop.step_fn, 0.0,
                                         np.random.default_rng(0), loop.schedule.hold)
    assert len(steps) == loop.schedule.total() and loop.solves - 1 == resolves == 3
    np.testing.assert_array_equal(steps[-1].x, x_study)


def _corridor_mpc(margin: float):
    """unicycle-corridor, shrinking lockstep MPC with the plant's defaults (the RK4 plant, re-solves every
    5 steps, full ADMM budget) and ``mpc_margin`` = ``margin``, answered by the solver nodes' rule: the summary,
    the margins asked, the plans (the step each was asked at, its states) and the steps executed."""
    spec = api.resolve("unicycle-corridor", 0, 0)
    p = spec.problem
    loop = PlantLoop(p, plant_settings({"mpc": True, "mpc_lockstep": True, "mpc_margin": margin}))
    first = loop.ask()
    nominal = solve_admm(tighten(p, first.margin), spec.options)
    loop.adopt(nominal.x, nominal.u, nominal.gains, nominal.r)
    duals = {"now": DualStart(nominal.v, nominal.w, nominal.rho)}
    margins, plans = [first.margin], [(0, np.asarray(nominal.x))]

    def solve(ask):
        margins.append(ask.margin)
        res = solve_admm(tighten(advance(p, ask.start_step, ask.x0), ask.margin), spec.options, u_init=ask.u_init,
                         dual_start=shifted_duals(duals["now"], ask.shift))
        duals["now"] = DualStart(res.v, res.w, res.rho)
        plans.append((loop.t, np.asarray(res.x)))
        return res.x, res.u, res.gains, res.r

    steps = _run(loop, solve)
    return loop.summary(), margins, plans, steps


def test_the_corridor_is_crossed_without_a_margin_and_held_with_one():
    """The RK4 plant is not the solvers' Euler model: planned on the corridor's boundary, the closed loop
    leaves it (mpc_margin 0, today's behaviour before the margin); with the default margin (the largest
    measured deviation from the plan) every re-solve plans inside and no step leaves the corridor, and the
    goal is still reached."""
    bare, margins0, _, _ = _corridor_mpc(0.0)
    assert bare["constraint_violations"] > 0 and bare["max_violation"] > 1e-3
    assert bare["model_error"] is None and margins0 == [0.0] * 4
    default = plant_settings({}).mpc_margin
    assert default == 1.0
    held, margins, _, _ = _corridor_mpc(default)
    assert held["constraint_violations"] == 0 and held["success"]
    e = held["model_error"]
    assert 0.1 < e < 0.2  # Euler against RK4 at dt 0.1, added up over a re-solve's steps (measured 0.122)
    assert margins[0] == 0.0 and all(0 < m <= default * e for m in margins[1:]) and margins[-1] == default * e


def test_the_measured_model_error_is_the_largest_deviation_from_the_plan_along_the_corridor():
    """The model error a margin is derived from, computed by hand from a recorded run: each step's state
    against the state the plan it ran under predicted for it (the plan adopted at step ``a`` predicts step
    ``s`` at its index ``min(s, N) - a``, held past the final time), along the corridor's normals (the x and y
    axes: ``max(|dx|, |dy|)``), its largest so far; each re-solve's margin is the largest up to its step. It is
    more than the largest one-step error ``x_{t+1} - f(x_t, u_t)`` (what the margin was before): the error adds
    up between re-solves."""
    p = api.resolve("unicycle-corridor", 0, 0).problem
    for c in p.state_constraints:  # the corridor is two bounds on the position's axes: its normals are x and y
        assert np.array_equal(np.abs(c.G), [[1, 0, 0], [1, 0, 0]]) or np.array_equal(np.abs(c.G), [[0, 1, 0]] * 2)
    assert np.array_equal(p.C, np.eye(3))
    held, margins, plans, steps = _corridor_mpc(1.0)
    assert [a for a, _ in plans] == [0, 5, 10, 15] and len(steps) == p.N + 10
    deviations, one_step, x = [], [], np.asarray(p.x0, dtype=float)
    euler = lambda x, u: x + p.dt * np.array([u[0] * np.cos(x[2]), u[0] * np.sin(x[2]), u[1]])  # noqa: E731
    for step in steps:
        a, xs = [plan for plan in plans if plan[0] < step.t][-1]  # the plan this step ran under
        d = step.x - xs[min(step.t, p.N) - a]
        deviations.append(max(abs(d[0]), abs(d[1])))
        e = step.x - euler(x, step.u)  # the unicycle's Euler model, the solvers' (scenario: integrator euler)
        one_step.append(max(abs(e[0]), abs(e[1])))
        x = step.x
    assert held["model_error"] == pytest.approx(max(deviations), rel=0, abs=1e-12)
    for (a, _), m in zip(plans[1:], margins[1:]):  # (asked at step a, after its state was measured)
        assert m == pytest.approx(max(deviations[:a]), rel=0, abs=1e-12)
    assert 0.08 < max(one_step) < 0.1 and max(deviations) > 1.2 * max(one_step)  # measured 0.088 and 0.122


def test_a_restarted_loop_plans_its_first_solve_without_the_margin_of_the_run_before():
    """A serving plant restarts its loop for each goal: the model error measured on the goal before is that
    run's, so the next goal's first request asks for no margin (as a fresh plant's), and an answer does not
    depend on the goal before it."""
    spec = api.resolve("unicycle-corridor", 0, 0)
    p = spec.problem
    loop = PlantLoop(p, plant_settings({"mpc": True, "mpc_lockstep": True}))
    assert loop.ask().margin == 0.0
    res = solve_admm(p, spec.options)
    loop.adopt(res.x, res.u, res.gains, res.r)

    def solve(ask):
        r = solve_admm(tighten(advance(p, ask.start_step, ask.x0), ask.margin), spec.options, u_init=ask.u_init)
        return r.x, r.u, r.gains, r.r

    _run(loop, solve)
    assert loop.summary()["model_error"] > 0
    loop.restart(spec.problem.x0)
    assert loop.summary()["model_error"] is None and loop.ask().margin == 0.0


def test_a_margin_tightens_constraints_and_grows_obstacles():
    spec = api.resolve("unicycle-obstacle", 0, 0)
    p = spec.problem
    assert tighten(p, 0.0) is p
    q = tighten(p, 0.1)
    for a, b in zip(p.obstacles, q.obstacles):
        np.testing.assert_allclose(np.subtract(b.lower, a.lower), -0.1)
        np.testing.assert_allclose(np.subtract(b.upper, a.upper), 0.1)
    c = api.resolve("unicycle-corridor", 0, 0).problem
    for a, b in zip(c.state_constraints, tighten(c, 0.1).state_constraints):
        np.testing.assert_allclose(a.h - b.h, 0.1 * np.linalg.norm(a.G, axis=1))
    for a, b in zip(c.state_constraints, tighten(c, 5.0).state_constraints):  # capped: never an empty set
        assert a.G.shape[0] == 2  # a bound: its lower and upper rows, 1 apart
        np.testing.assert_allclose(a.h - b.h, 0.45 * np.linalg.norm(a.G, axis=1))
    tighten(spec.problem, 5.0)  # (the obstacle's workspace box: capped too)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="margin"):
            tighten(c, bad)
