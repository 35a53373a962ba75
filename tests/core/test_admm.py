"""ADMM (eq. 6) against the whole OCP solved directly, and the loop's bookkeeping."""

import cvxpy as cp
import numpy as np
import pytest

from lca_ros import scenarios
from lca_ros.core.admm import ADMMOptions, solve_admm
from lca_ros.core.problem import AffineConstraint


def direct_qp(problem, extra_constraints=()):
    """min C_x(x) + C_u(u) s.t. x_{t+1} = A x_t + B u_t, x_0 = xi, (G x_t <= h): one QP."""
    N, n, m = problem.N, problem.n, problem.m
    x, u = cp.Variable((N + 1, n)), cp.Variable((N, m))
    cons = [x[0] == problem.x0]
    cons += [x[t + 1] == problem.A @ x[t] + problem.B @ u[t] for t in range(N)]
    for c in extra_constraints:
        cons += [c.G @ x[t] <= c.h for t in c.steps]
    Lq = np.linalg.cholesky(problem.Q[0])  # Q_t = I for linear2d
    Lr = np.linalg.cholesky(problem.R)
    obj = cp.sum_squares((x - problem.goal_ref) @ Lq) + cp.sum_squares(u @ Lr)
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    return x.value, u.value, prob.value


TIGHT = ADMMOptions(rho=25.0, tol=1e-8, max_iters=5000)


def _assert_direct_qp_optimum(p, res, extra=()):
    """ADMM's answer is the whole problem's optimum solved directly (cost to 1e-4, states to 1e-3), with x = r."""
    x, u, cost = direct_qp(p, extra)
    assert res.converged
    assert abs(p.cost(res.x, res.u) - cost) / cost <= 1e-4
    np.testing.assert_allclose(res.x, x, atol=1e-3)
    np.testing.assert_allclose(res.r, res.x, atol=1e-3)


def test_linear2d_admm_equals_the_direct_qp():
    p = scenarios.get("linear2d").build()
    _assert_direct_qp_optimum(p, solve_admm(p, TIGHT))


def test_linear2d_with_a_corridor_equals_the_direct_qp():
    p0 = scenarios.get("linear2d").build()
    band = AffineConstraint(G=np.array([[1.0, 0.0], [-1.0, 0.0]]), h=np.array([1.2, 1.2]),
                            steps=tuple(range(1, p0.N + 1)), name="band |x1| <= 1.2")
    p = p0.replace(state_constraints=(band,))
    res = solve_admm(p, TIGHT)
    x, u, cost = direct_qp(p, (band,))
    assert res.converged
    assert np.max(np.abs(x[:, 0])) == pytest.approx(1.2, abs=1e-6)  # the constraint is active
    assert abs(p.cost(res.x, res.u) - cost) / cost <= 1e-4
    np.testing.assert_allclose(res.x, x, atol=1e-3)
    assert band.violation(res.r) <= 1e-6


def test_bookkeeping_oracle_calls_history_and_max_iters():
    p = scenarios.get("linear2d").build()
    res = solve_admm(p, ADMMOptions(tol=1e-12, max_iters=3))
    assert not res.converged and res.iterations == 3
    assert res.oracle_calls == 3 * (1 + 1)  # linear tracker counts 1 per solve
    assert len(res.history["primal_residual"]) == 3
    assert res.primal_residual == res.history["primal_residual"][-1]


def test_unicycle_admm_converges_and_reaches_the_goal():
    from lca_ros.api import executed_terminal_error

    x0 = scenarios.initial_state("unicycle", 0, 0)
    p = scenarios.get("unicycle").build(x0=x0)
    res = solve_admm(p)
    assert res.converged
    assert res.primal_residual <= 1e-2 and res.dual_residual <= 1e-2
    assert executed_terminal_error(p, res.u) <= 0.5


@pytest.mark.parametrize("name, ic", [("unicycle", 1), ("quadrotor", 0), ("cartpole", 2), ("unicycle-corridor", 4),
                                      ("unicycle-loworder-corridor", 3), ("unicycle-loworder-corridor-speed", 0),
                                      ("unicycle-loworder-corridor-speed", 3)])
def test_fused_path_agrees_with_the_layered_path(name, ic):
    """The one-jit loop and the layer-by-layer loop (the node graph's) give the same answer; with
    the corridor (and the speed limit) the fused loop runs the clipped closed forms."""
    from dataclasses import replace

    from lca_ros.core import fused as fused_mod

    sc = scenarios.get(name)
    p = sc.build(x0=scenarios.initial_state(name, ic, 0))
    assert fused_mod.eligible(p)
    opts = replace(sc.options, max_iters=400)
    fused = solve_admm(p, opts)
    layered = solve_admm(p, replace(opts, fused=False))
    assert fused.iterations == layered.iterations and fused.oracle_calls == layered.oracle_calls
    assert fused.converged == layered.converged
    np.testing.assert_allclose(fused.x, layered.x, atol=1e-6)
    np.testing.assert_allclose(fused.u, layered.u, atol=1e-6)
    np.testing.assert_allclose(fused.history["primal_residual"], layered.history["primal_residual"], rtol=1e-6,
                               atol=1e-9)
    assert fused.history["stop_reason"] == layered.history["stop_reason"]
    if p.input_box is not None:
        np.testing.assert_allclose(fused.a, layered.a, atol=1e-6)
        np.testing.assert_allclose(fused.w, layered.w, atol=1e-6)
    for name_, v in p.constraint_violation(fused.r, fused.a).items():
        assert v <= 1e-9, name_


def test_planners_that_need_a_solver_stay_layered():
    from lca_ros.core import fused as fused_mod

    assert not fused_mod.eligible(scenarios.get("unicycle-obstacle").build())
    assert not fused_mod.eligible(scenarios.get("linear2d").build())  # the exact LQR tracker
    p = scenarios.get("unicycle-corridor").build()
    slanted = AffineConstraint(G=np.array([[1.0, 1.0, 0.0]]), h=np.array([6.0]), steps=(3,), name="slanted")
    assert not fused_mod.eligible(p.replace(state_constraints=p.state_constraints + (slanted,)))


@pytest.mark.parametrize("fused", [True, False])
def test_dynamically_infeasible_constraints_stop_as_stalled_not_diverged(fused):
    """From x0 = (-2.3, -0.2, -1.2) no input with |v| <= 7 reaches the corridor x in [0, 1] at
    step 1: x = r is unreachable, the primal residual stalls and ADMM stops, not converged (the
    fused loop applies the same stall rule, at the same iteration)."""
    x0 = scenarios.initial_state("unicycle-loworder-corridor-speed", 4, 0)
    p = scenarios.get("unicycle-loworder-corridor-speed").build(x0=x0)
    res = solve_admm(p, ADMMOptions(stall_iters=100, fused=fused))
    other = solve_admm(p, ADMMOptions(stall_iters=100, fused=not fused))
    assert res.iterations == other.iterations
    assert not res.converged and res.history["stop_reason"] == "stalled"
    assert res.iterations < 1000
    assert np.all(np.isfinite(res.x)) and np.max(np.abs(res.x)) < 100
    reachable = x0[0] + 0.1 * 7.0 * abs(np.cos(x0[2]))
    assert reachable < 0.0  # the corridor's x >= 0 really is out of reach at step 1


@pytest.mark.parametrize("overrides, iters", [({"rho": 25.0, "relax": 1.0, "rho_rule": "balance"}, 3), ({}, 1)])
def test_fused_and_layered_agree_step_by_step_on_a_sensitive_problem(overrides, iters):
    """quadrotor-loworder amplifies rounding (about 100x per iteration around k = 5 with the
    former defaults, rho0 = 25, balancing, 2 tracker iterations): the two paths agree to 1e-9
    over the first iterations, which is what can be asked of them there. With our defaults
    (rho0 = 0.5, alpha = 1.6), and with the paper's 10 tracker iterations, the amplification is
    far stronger (measured: 1e-12 after the first iteration, 6e-3 after the second; 1e-3 after the
    second with variant=paper), so there only the first iteration is held to it."""
    from dataclasses import replace

    sc = scenarios.get("quadrotor-loworder")
    p = sc.build(x0=scenarios.initial_state("quadrotor-loworder", 0, 0))
    opts = replace(sc.options, max_iters=iters, **overrides)
    a, b = solve_admm(p, opts), solve_admm(p, replace(opts, fused=False))
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(a.history["primal_residual"], b.history["primal_residual"], rtol=1e-9)


@pytest.mark.parametrize("fused", [True, False])
def test_warm_start_from_the_previous_solution_converges_at_once(fused):
    """Receding horizon: (u, v, w, rho) of a converged solve restart it within a few iterations."""
    from dataclasses import replace

    from lca_ros.core.admm import DualStart, shift_plan

    p = scenarios.get("unicycle").build(x0=scenarios.initial_state("unicycle", 2, 0))
    opts = replace(ADMMOptions(), fused=fused)
    cold = solve_admm(p, opts)
    warm = solve_admm(p, opts, u_init=cold.u, dual_start=DualStart(cold.v, cold.w, cold.rho))
    assert cold.converged and warm.converged
    assert warm.iterations <= 3 < cold.iterations
    # within the stopping band: ||C x - r||^2 <= tol = 1e-2 lets a converged x sit up to 0.1 off r
    # (measured here: 0.063 with our defaults, 0.032 with variant=paper)
    np.testing.assert_allclose(warm.x, cold.x, atol=0.1)
    np.testing.assert_array_equal(shift_plan(np.arange(4.0)[:, None], 1)[:, 0], [1.0, 2.0, 3.0, 3.0])


@pytest.mark.parametrize("overrides", [{"relax": 1.6, "rho_rule": "spectral"}, {"relax": 1.8, "rho_rule": "balance"},
                                       {"relax": 1.6, "balance_rho": False}])
def test_accelerated_admm_reaches_the_direct_qp_optimum(overrides):
    """Over-relaxed ADMM with either rho rule (and with a fixed rho) on linear2d, with and without
    a corridor: the same optimum as the QP solved directly. (At tol = 1e-8 and a fixed rho the
    corridor case's primal residual plateaus for more than the default 50-iteration stall
    window before it converges, so the window is widened here.)"""
    from dataclasses import replace

    p0 = scenarios.get("linear2d").build()
    band = AffineConstraint(G=np.array([[1.0, 0.0], [-1.0, 0.0]]), h=np.array([1.2, 1.2]),
                            steps=tuple(range(1, p0.N + 1)), name="band |x1| <= 1.2")
    for p, extra in ((p0, ()), (p0.replace(state_constraints=(band,)), (band,))):
        _assert_direct_qp_optimum(p, solve_admm(p, replace(TIGHT, stall_iters=1000, **overrides)), extra)


def test_over_relaxation_cuts_iterations_at_a_fixed_rho_on_linear2d():
    """Boyd sec. 3.4.3: at the same fixed rho, alpha = 1.6 needs fewer iterations than alpha = 1."""
    from dataclasses import replace

    p = scenarios.get("linear2d").build()
    base = replace(TIGHT, balance_rho=False)
    plain, relaxed = solve_admm(p, replace(base, relax=1.0)), solve_admm(p, replace(base, relax=1.6))
    assert plain.converged and relaxed.converged
    assert relaxed.iterations < 0.8 * plain.iterations


def test_variant_paper_is_relax_1_balance_tracker_iters_10():
    from dataclasses import replace

    from lca_ros.core.admm import VARIANTS

    paper = ADMMOptions(variant="paper")
    assert (paper.relax, paper.rho_rule, paper.tracker_iters, paper.rho) == (1.0, "balance", 10, 25.0)
    spelled = ADMMOptions(**VARIANTS["paper"])
    assert replace(paper, variant="ours") == spelled
    # the preset wins over a conflicting setting; ours is the default
    assert ADMMOptions(variant="paper", relax=1.6).relax == 1.0
    assert ADMMOptions().variant == "ours" and ADMMOptions().relax != 1.0
    with pytest.raises(ValueError, match="variant"):
        ADMMOptions(variant="fast")
    # and it solves as the spelled-out options do, on the fused and the layered path
    sc = scenarios.get("unicycle")
    p = sc.build(x0=scenarios.initial_state("unicycle", 0, 0))
    for fused in (True, False):
        a = solve_admm(p, replace(sc.options, variant="paper", fused=fused))
        b = solve_admm(p, replace(sc.options, **VARIANTS["paper"], fused=fused))
        assert a.oracle_calls == b.oracle_calls
        np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize("name, ic", [("unicycle", 3), ("quadrotor", 1)])
@pytest.mark.parametrize("overrides", [{"variant": "paper"}, {"relax": 1.6, "rho_rule": "balance"}])
def test_fused_and_layered_agree_for_both_variants(name, ic, overrides):
    from dataclasses import replace

    sc = scenarios.get(name)
    p = sc.build(x0=scenarios.initial_state(name, ic, 0))
    opts = replace(sc.options, max_iters=400, **overrides)
    fused, layered = solve_admm(p, opts), solve_admm(p, replace(opts, fused=False))
    assert fused.iterations == layered.iterations and fused.oracle_calls == layered.oracle_calls
    np.testing.assert_allclose(fused.x, layered.x, atol=1e-6)
    np.testing.assert_allclose(fused.history["rho"], layered.history["rho"], rtol=1e-9)


def test_relaxed_linear_gains_are_written_for_the_returned_reference():
    """The LQR tracker tracks h = alpha r + (1 - alpha) C x^k; its 2DOF gains are rebased so that
    the law applied with the returned r (what the plant is given) retraces x exactly."""
    from lca_ros.core.tracker.lqr import rollout_2dof

    p = scenarios.get("linear2d").build()
    res = solve_admm(p, ADMMOptions(relax=1.6))
    assert res.converged
    x, u = rollout_2dof(p.A, p.B, res.gains, res.r, p.x0)
    np.testing.assert_allclose(x, res.x, atol=1e-9)
    np.testing.assert_allclose(u, res.u, atol=1e-9)
