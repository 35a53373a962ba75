"""The r-update (paper eq. 6a, appendix eqs. 21-22): closed form, corridor QP, input box,
obstacle MIQP, infeasibility diagnosis, parameter reuse."""

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import lca_ros._jax  # noqa: F401  (float64 before any tracing)
from lca_ros.core.planner import InfeasiblePlanError, Planner, big_m, closed_form_r
from lca_ros.core.problem import AffineConstraint, InputBox, Problem, Rectangle

N = 20
RHO = 25.0
OBSTACLE = Rectangle((1.0, 0.5), (1.5, 1.0), name="box obstacle")
WORKSPACE = (np.array([-1.0, -1.0]), np.array([4.0, 4.0]))


def corridor(q, N=N):
    Gx, Gy = np.zeros((2, q)), np.zeros((2, q))
    Gx[0, 0], Gx[1, 0] = 1.0, -1.0
    Gy[0, 1], Gy[1, 1] = 1.0, -1.0
    return (
        AffineConstraint(Gx, np.array([1.0, 0.0]), tuple(range(0, N // 2 + 1)), "corridor"),
        AffineConstraint(Gy, np.array([2.5, -1.5]), tuple(range(N // 2 + 1, N + 1)), "corridor"),
    )


def unicycle(full=False, x0=(0.5, 0.0, 0.0), **kw):
    """Unicycle-like 3-state, 2-input problem; r = (x1, x2) (low order) or the full state."""
    C = np.eye(3) if full else np.eye(2, 3)
    q = C.shape[0]
    Q = np.stack([0.1 * np.eye(q)] * N + [1000.0 * np.eye(q)])
    goal_r = np.array([3.0, 2.0, 0.0][:q])
    f = lambda x, u, t: x + 0.1 * jnp.array([u[0] * jnp.cos(x[2]), u[0] * jnp.sin(x[2]), u[1]])
    args = dict(
        name="unicycle", dynamics=f, x0=np.array(x0, dtype=float), horizon=N, m=2, C=C, Q=Q,
        goal_ref=np.tile(goal_r, (N + 1, 1)), R=0.01 * np.eye(2), u_ref=np.zeros(2),
        goal=np.array([3.0, 2.0]), goal_index=(0, 1),
    )
    args.update(kw)
    return Problem(**args)


def straight_y(p, rng=None, noise=0.0):
    """A y_r from C x0 straight to the goal (passes through the obstacle box)."""
    y = np.linspace(p.C @ p.x0, p.goal_ref[-1], p.N + 1)
    if rng is not None:
        y = y + noise * rng.standard_normal(y.shape)
    return y


def reference_solution(p, y_r, rho, y_a=None, skip0=True):
    """An independent cvxpy model of eq. (6a)/(21)-(22) on the full r [N+1, q]."""
    r = cp.Variable((p.N + 1, p.q))
    obj = sum(cp.quad_form(r[t] - p.goal_ref[t], p.Q[t]) for t in range(p.N + 1))
    obj += rho / 2 * cp.sum_squares(y_r - r)
    cons = [r[0] == p.C @ p.x0]
    for c in p.state_constraints:
        for t in c.steps:
            if t >= 1 or not skip0:
                cons.append(c.G @ r[t] <= c.h)
    a = None
    if y_a is not None:
        a = cp.Variable((p.N, p.m))
        obj += rho / 2 * cp.sum_squares(y_a - a)
        for k in range(p.m):
            if np.isfinite(p.input_box.upper[k]):
                cons.append(a[:, k] <= p.input_box.upper[k])
            if np.isfinite(p.input_box.lower[k]):
                cons.append(a[:, k] >= p.input_box.lower[k])
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return r.value, (None if a is None else a.value)


# ---- closed form ---------------------------------------------------------------------------
@pytest.mark.parametrize("full", [False, True])
def test_closed_form_matches_cvxpy_and_pins_r0(full):
    p = unicycle(full=full)
    rng = np.random.default_rng(1)
    y = straight_y(p, rng, 0.3)
    r_ref, _ = reference_solution(p, y, RHO)
    r = closed_form_r(p.Q, p.goal_ref, y, RHO, p.C @ p.x0)
    np.testing.assert_allclose(r, r_ref, atol=1e-8, rtol=0)
    np.testing.assert_array_equal(r[0], p.C @ p.x0)
    plan = Planner(p).update(y, RHO)
    assert plan.status == "closed_form" and plan.a is None
    assert Planner(p).prob is None  # no solver problem built at all
    np.testing.assert_allclose(plan.r, r_ref, atol=1e-8, rtol=0)


def test_closed_form_traces_under_jit():
    p = unicycle()
    y = straight_y(p, np.random.default_rng(2), 0.3)
    f = jax.jit(lambda Q, g, y, rho, r0: closed_form_r(Q, g, y, rho, r0, xp=jnp))
    r_jax = f(jnp.asarray(p.Q), jnp.asarray(p.goal_ref), jnp.asarray(y), jnp.asarray(RHO), jnp.asarray(p.C @ p.x0))
    np.testing.assert_allclose(np.asarray(r_jax), closed_form_r(p.Q, p.goal_ref, y, RHO, p.C @ p.x0), atol=1e-12)
    # rho as a traced value, re-used with another value without retracing errors
    r2 = f(jnp.asarray(p.Q), jnp.asarray(p.goal_ref), jnp.asarray(y), jnp.asarray(3.0), jnp.asarray(p.C @ p.x0))
    np.testing.assert_allclose(np.asarray(r2), closed_form_r(p.Q, p.goal_ref, y, 3.0, p.C @ p.x0), atol=1e-12)


# ---- corridor and input box ----------------------------------------------------------------
@pytest.mark.parametrize("full", [False, True])
@pytest.mark.parametrize("with_box", [False, True])
@pytest.mark.parametrize("input_in_qp", [False, True])
def test_corridor_and_input_box(full, with_box, input_in_qp):
    q = 3 if full else 2
    box = InputBox(np.array([-7.0, -np.inf]), np.array([7.0, np.inf])) if with_box else None
    # x0 outside the step-0 corridor (x0 = -0.5 < 0): r_0 is pinned, step 0 is skipped
    p = unicycle(full=full, x0=(-0.5, 0.0, 0.0), state_constraints=corridor(q), input_box=box)
    rng = np.random.default_rng(3)
    y = straight_y(p, rng, 0.5)
    y_a = 10.0 * rng.standard_normal((N, 2)) if with_box else None
    planner = Planner(p, input_in_qp=input_in_qp, exact_boxes=False)
    plan = planner.update(y, RHO, y_a)
    assert plan.status == "optimal"
    np.testing.assert_array_equal(plan.r[0], p.C @ p.x0)
    viol = planner.violation(plan.r, plan.a)
    assert max(viol.values()) <= 1e-6, viol
    # problem.constraint_violation agrees once step 0 (pinned, out of the corridor) is left out
    r_check = plan.r.copy()
    r_check[0] = np.clip(r_check[0], [0.0] + [-np.inf] * (q - 1), [1.0] + [np.inf] * (q - 1))
    assert max(p.constraint_violation(r_check, plan.a).values()) <= 1e-6
    for c in p.state_constraints:  # every constrained step by hand
        for t in c.steps:
            if t >= 1:
                assert np.all(c.G @ plan.r[t] <= c.h + 1e-6)
    r_ref, a_ref = reference_solution(p, y, RHO, y_a)
    np.testing.assert_allclose(plan.r, r_ref, atol=1e-6, rtol=0)
    if with_box:
        assert np.all(np.abs(plan.a[:, 0]) <= 7.0 + 1e-6)
        np.testing.assert_allclose(plan.a, a_ref, atol=1e-6, rtol=0)
        assert np.any(np.abs(y_a[:, 0]) > 7.0)  # the box is active
    else:
        assert plan.a is None
    # the corridor is active: the unconstrained optimum violates it
    free = closed_form_r(p.Q, p.goal_ref, y, RHO, p.C @ p.x0)
    assert max(Planner(p).violation(free).values()) > 1e-2


def test_input_box_only_needs_no_solver():
    box = InputBox(np.array([-7.0, -np.inf]), np.array([7.0, np.inf]))
    p = unicycle(input_box=box)
    planner = Planner(p)
    assert planner.prob is None
    y_a = np.full((N, 2), 9.0)
    plan = planner.update(straight_y(p), RHO, y_a)
    np.testing.assert_allclose(plan.a[:, 0], 7.0)
    np.testing.assert_allclose(plan.a[:, 1], 9.0)
    with pytest.raises(ValueError, match="y_a"):
        planner.update(straight_y(p), RHO)


# ---- obstacles -----------------------------------------------------------------------------
@pytest.mark.parametrize("full", [False, True])
def test_obstacle_points_outside_and_methods_agree(full):
    q = 3 if full else 2
    ws = (np.r_[WORKSPACE[0], [-10.0]][:q], np.r_[WORKSPACE[1], [10.0]][:q])
    p = unicycle(full=full, obstacles=(OBSTACLE,), workspace=ws)
    y = straight_y(p)
    free = closed_form_r(p.Q, p.goal_ref, y, RHO, p.C @ p.x0)
    assert np.max(OBSTACLE.depth(free[1:])) > 0.05  # unconstrained optimum passes through the box

    plans = {}
    for method in ("enumerate", "bigm"):
        planner = Planner(p, obstacle_method=method)
        plan = planner.update(y, RHO)
        assert np.all(OBSTACLE.depth(plan.r[1:]) <= 1e-6), OBSTACLE.depth(plan.r[1:])
        assert max(planner.violation(plan.r).values()) <= 1e-6
        assert p.constraint_violation(plan.r)[OBSTACLE.name] <= 1e-6
        lo, hi = ws
        assert np.all(plan.r[1:] >= lo - 1e-6) and np.all(plan.r[1:] <= hi + 1e-6)
        plans[method] = (planner, plan)
    # the big-M MIQP: binaries respect sum <= 3 and select a face the point actually satisfies
    planner, plan = plans["bigm"]
    b = np.round(planner._b[0].value)
    assert np.all(b.sum(axis=1) <= 3)
    (xmin, ymin), (xmax, ymax) = OBSTACLE.lower, OBSTACLE.upper
    s = np.stack([plan.r[1:, 0] - xmin, xmax - plan.r[1:, 0], plan.r[1:, 1] - ymin, ymax - plan.r[1:, 1]], 1)
    assert np.all(s[b == 0] <= 1e-6)
    # the exact disjunctive enumeration and SCIP on big-M find the same optimum
    cost = lambda r: p.state_cost(r) + RHO / 2 * np.sum((y - r) ** 2)
    c_enum, c_bigm = cost(plans["enumerate"][1].r), cost(plans["bigm"][1].r)
    assert c_enum <= c_bigm + 1e-6 * max(1.0, abs(c_bigm))
    assert abs(c_enum - c_bigm) <= 1e-5 * max(1.0, abs(c_bigm))


def test_big_m_derived_from_workspace():
    p = unicycle(obstacles=(OBSTACLE,), workspace=WORKSPACE)
    planner = Planner(p, obstacle_method="bigm")
    M = planner.big_M[0]
    lo, hi = WORKSPACE
    span = float(np.max(hi - lo))
    # largest violation inside the workspace per face, plus a small margin; far from 1e8
    worst = np.array([hi[0] - 1.0, 1.5 - lo[0], hi[1] - 0.5, 1.0 - lo[1]])
    assert np.all(M >= worst) and np.all(M <= worst + 0.05 * span)
    assert np.all(M <= span + 0.05 * span)
    # scales with the workspace
    M2 = big_m(OBSTACLE, (2 * lo, 2 * hi))
    assert np.all(M2 > M)
    with pytest.raises(ValueError, match="finite"):
        big_m(OBSTACLE, (np.array([-np.inf, -1.0]), hi))


def test_obstacle_with_corridor_and_box():
    box = InputBox(np.array([-7.0, -np.inf]), np.array([7.0, np.inf]))
    ob = Rectangle((0.2, 0.4), (0.8, 0.9), name="pillar")  # inside the first corridor leg
    p = unicycle(state_constraints=corridor(2), input_box=box, obstacles=(ob,), workspace=WORKSPACE)
    rng = np.random.default_rng(5)
    y = np.linspace(p.C @ p.x0, [0.5, 2.0], N + 1)
    plan = Planner(p).update(y, RHO, 10 * rng.standard_normal((N, 2)))
    viol = Planner(p).violation(plan.r, plan.a)
    assert max(viol.values()) <= 1e-6, viol


# ---- infeasibility -------------------------------------------------------------------------
def test_empty_polytope_is_named():
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    bad = AffineConstraint(G, np.array([0.0, -1.0]), (3,), "wall")  # x <= 0 and x >= 1
    p = unicycle(state_constraints=corridor(2) + (bad,))
    planner = Planner(p)
    with pytest.raises(InfeasiblePlanError, match=r"state constraint 'wall' is empty at step 3\b"):
        planner.update(straight_y(p), RHO)
    msg = planner.diagnose()
    assert "corridor" not in msg and "\n" not in msg


def test_corridor_incompatible_with_workspace_is_named():
    # corridor x in [0, 1] at steps 1..10 but the workspace starts at x = 2
    ws = (np.array([2.0, -1.0]), np.array([4.0, 4.0]))
    p = unicycle(state_constraints=corridor(2), obstacles=(Rectangle((2.5, 0.5), (3.0, 1.0)),), workspace=ws)
    for method in ("enumerate", "bigm"):
        with pytest.raises(InfeasiblePlanError) as err:
            Planner(p, obstacle_method=method).update(straight_y(p), RHO)
        msg = str(err.value)
        assert "state constraint 'corridor' together with workspace bounds is infeasible at steps 1-10" in msg
        assert "\n" not in msg


def test_corridor_blocked_by_obstacle_is_named():
    ob = Rectangle((-0.5, -2.0), (1.5, 5.0), name="slab")  # covers the whole corridor width
    p = unicycle(state_constraints=corridor(2), obstacles=(ob,), workspace=WORKSPACE)
    with pytest.raises(InfeasiblePlanError, match=r"'corridor' together with .*'slab' is infeasible at steps 1-10"):
        Planner(p).update(straight_y(p), RHO)


def test_pinned_r0_outside_corridor_is_not_infeasible():
    p = unicycle(x0=(5.0, 5.0, 0.0), state_constraints=corridor(2))
    plan = Planner(p).update(straight_y(p), RHO)
    np.testing.assert_array_equal(plan.r[0], [5.0, 5.0])


def test_verification_rejects_bad_solver_output(monkeypatch):
    p = unicycle(state_constraints=corridor(2))
    planner = Planner(p, exact_boxes=False)
    planner.update(straight_y(p), RHO)
    # simulate a solver that reports success with a point outside the corridor
    def bad_solve(prob, solver):
        planner._r.value = np.full((N + 1, 2), 9.0)
        return "optimal"

    monkeypatch.setattr(planner, "_solve", bad_solve)
    with pytest.raises(InfeasiblePlanError, match="violates 'corridor'"):
        planner.update(straight_y(p), RHO)


# ---- re-use --------------------------------------------------------------------------------
@pytest.mark.parametrize("kw", [dict(state_constraints=corridor(2)), dict(obstacles=(OBSTACLE,), workspace=WORKSPACE)])
def test_repeated_updates_reuse_problem_and_new_x0(kw):
    p = unicycle(**kw)
    planner = Planner(p, exact_boxes=False)
    prob = planner.prob
    assert prob.is_dcp(dpp=True)
    rng = np.random.default_rng(7)
    for k in range(4):
        x0 = np.array([0.5 + 0.1 * k, 0.1 * k, 0.3])
        y = straight_y(p, rng, 0.2)
        plan = planner.update(y, RHO * (1 + k), x0=x0)
        assert planner.prob is prob and planner.n_builds == 1
        np.testing.assert_array_equal(plan.r[0], p.C @ x0)
        assert max(planner.violation(plan.r).values()) <= 1e-6
        if "state_constraints" in kw:  # matches a freshly built independent solve
            r_ref, _ = reference_solution(p.replace(x0=x0), y, RHO * (1 + k))
            np.testing.assert_allclose(plan.r, r_ref, atol=1e-6, rtol=0)


@pytest.mark.parametrize("full_order", [False, True])
def test_axis_bounds_are_solved_exactly_without_a_solver(full_order):
    """The clipped closed form equals the cvxpy QP on the paper's corridor (+ input box)."""
    box = InputBox(np.array([-7.0, -np.inf]), np.array([7.0, np.inf]))
    p = unicycle(full=full_order, state_constraints=corridor(3 if full_order else 2), input_box=box)
    rng = np.random.default_rng(3)
    y = straight_y(p, rng, 0.5)
    y_a = 10 * rng.standard_normal((N, 2))
    fast, ref = Planner(p), Planner(p, exact_boxes=False)
    assert fast.prob is None and ref.prob is not None
    a, b = fast.update(y, RHO, y_a), ref.update(y, RHO, y_a)
    np.testing.assert_allclose(a.r, b.r, atol=1e-6)
    np.testing.assert_allclose(a.a, b.a, atol=1e-9)
    assert max(fast.violation(a.r, a.a).values()) <= 0.0


# ---- the solve path and the solver chain (issue 30, item 5) ---------------------------------
def test_the_solve_path_is_picked_once_by_the_closed_form_rule_the_fused_loop_shares():
    from lca_ros.core.fused import eligible
    from lca_ros.core.planner import closed_form_bounds

    slanted = AffineConstraint(np.array([[1.0, 1.0]]), np.array([4.0]), tuple(range(1, N + 1)), "slanted")
    cases = {"closed_form": [unicycle(), unicycle(state_constraints=corridor(2))],
             "qp": [unicycle(state_constraints=(slanted,))],
             "enumerate": [unicycle(obstacles=(OBSTACLE,), workspace=WORKSPACE)]}
    for path, problems in cases.items():
        for p in problems:
            planner = Planner(p)
            assert planner.path == path
            assert (closed_form_bounds(p) is not None) == (path == "closed_form") == eligible(p)
    assert Planner(unicycle(state_constraints=corridor(2)), exact_boxes=False).path == "qp"
    assert Planner(unicycle(obstacles=(OBSTACLE,), workspace=WORKSPACE), obstacle_method="bigm").path == "bigm"


def test_a_failed_solve_falls_back_for_that_call_only():
    """The chain OSQP -> CLARABEL is not sticky: the call after a fallback tries OSQP first again
    (and each solver keeps its own compiled copy of the problem)."""
    p = unicycle(state_constraints=corridor(2))
    planner = Planner(p, exact_boxes=False)
    assert planner.qp_solvers == ("OSQP", "CLARABEL")
    real, tried = planner._solve, []

    def fail_osqp_once(prob, solver):
        tried.append(solver)
        if solver == "OSQP" and tried.count("OSQP") == 1:
            return "solver_error: forced"
        return real(prob, solver)

    planner._solve = fail_osqp_once
    rng = np.random.default_rng(5)
    ys = [straight_y(p, rng, 0.2) for _ in range(3)]
    plans = [planner.update(y, RHO) for y in ys]
    assert tried == ["OSQP", "CLARABEL", "OSQP", "OSQP"]
    assert planner.n_fallbacks == 1 and planner.last_solver == "OSQP" and planner.qp_solver == "OSQP"
    assert planner.n_builds == 1 and len(planner._copies) == 1
    exact = Planner(p)  # axis bounds: the clipped closed form is the exact r-update
    for i, (y, plan) in enumerate(zip(ys, plans)):  # each call's answer is the r-update's, whichever solver gave it
        # (polished OSQP to ~1e-12 here; CLARABEL at QP_OPTS's tolerances to ~1e-6)
        np.testing.assert_allclose(plan.r, exact.update(y, RHO).r, atol=1e-5 if i == 0 else 1e-9, rtol=0)
