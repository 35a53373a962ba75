"""iLQR (lca_ros.core.tracker.ilqr) against independent truths.

- stationarity: central finite differences of (numpy rollout + numpy cost) in U at the answer;
- feasibility: x is the rollout of u;
- an LQ problem: the QP solved by cvxpy, and the finite-horizon Riccati gains (numpy
  recursion; scipy's DARE for the long-horizon limit);
- no recompilation across x0 / cost / max_iters; scalar systems; ValueError on bad input.
"""

from __future__ import annotations

import cvxpy as cp
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import lca_ros._jax  # noqa: F401  (float64 before any tracing)
from lca_ros.core.problem import Problem
from lca_ros.core.tracker.cost import ILQRGains, TrackingCost, admm_tracking_cost
from lca_ros.core.tracker.ilqr import (
    ILQR,
    ILQRTracker,
    get_ilqr,
    ilqr_solve,
    linearize,
    lqr_backward,
    quadratize,
    rollout,
    solve_ilqr_baseline,
)

DT = 0.1


# ---- systems, written once for jax.numpy and numpy ---------------------------------------------
def pendulum(x, u, t, xp=jnp):
    """Damped pendulum, theta = 0 hanging, Euler dt = 0.1."""
    th, om = x[0], x[1]
    return xp.stack([th + DT * om, om + DT * (-9.81 * xp.sin(th) - 0.1 * om + u[0])])


def unicycle(x, u, t, xp=jnp):
    return xp.stack([x[0] + DT * u[0] * xp.cos(x[2]), x[1] + DT * u[0] * xp.sin(x[2]), x[2] + DT * u[1]])


def scalar_sys(x, u, t, xp=jnp):
    """x+ = x + dt (sin x + u), returned as a 0-d array (what trips trajax)."""
    return x[0] + DT * (xp.sin(x[0]) + u[0])


A_LIN = np.array([[1.0, DT], [0.0, 1.0]])
B_LIN = np.array([[0.5 * DT**2], [DT]])


def linear(x, u, t, xp=jnp):
    return xp.asarray(A_LIN) @ x + xp.asarray(B_LIN) @ u


def paper_cost(n, m, N, goal, Qs=0.1, Qf=1000.0, R=0.01) -> TrackingCost:
    W = np.tile(Qs * np.eye(n), (N + 1, 1, 1))
    W[-1] = Qf * np.eye(n)
    return TrackingCost(W=W, y=np.tile(np.asarray(goal, float), (N + 1, 1)), S=R * np.eye(m), c=np.zeros((N, m)))


def np_rollout(f, x0, U):
    X = [np.asarray(x0, float).reshape(-1)]
    for t, u in enumerate(U):
        X.append(np.reshape(f(X[-1], u, t, xp=np), -1))
    return np.array(X)


def np_cost(f, x0, U, cost: TrackingCost, C):
    return cost.value(np_rollout(f, x0, U), U, C)


def fd_grad(f, x0, U, cost, C, h=1e-6):
    g = np.zeros_like(U)
    for idx in np.ndindex(U.shape):
        e = np.zeros_like(U)
        e[idx] = h
        g[idx] = (np_cost(f, x0, U + e, cost, C) - np_cost(f, x0, U - e, cost, C)) / (2 * h)
    return g


CASES = {
    "pendulum": (pendulum, 2, 1, 40, np.zeros(2), np.array([np.pi, 0.0])),
    "unicycle": (unicycle, 3, 2, 20, np.zeros(3), np.array([3.0, 2.0, 0.0])),
}


# ---- the pieces ------------------------------------------------------------------------------------
def test_linearize_matches_finite_differences():
    rng = np.random.default_rng(0)
    X, U = rng.normal(size=(6, 3)), rng.normal(size=(5, 2))
    A, B = linearize(unicycle, jnp.asarray(X), jnp.asarray(U))
    h = 1e-6
    for t in range(5):
        for j in range(3):
            e = np.eye(3)[j] * h
            col = (unicycle(X[t] + e, U[t], t, xp=np) - unicycle(X[t] - e, U[t], t, xp=np)) / (2 * h)
            np.testing.assert_allclose(A[t][:, j], col, atol=1e-8)
        for j in range(2):
            e = np.eye(2)[j] * h
            col = (unicycle(X[t], U[t] + e, t, xp=np) - unicycle(X[t], U[t] - e, t, xp=np)) / (2 * h)
            np.testing.assert_allclose(B[t][:, j], col, atol=1e-8)


def test_rollout_matches_numpy():
    U = np.linspace(-1, 1, 10).reshape(5, 2)
    X = rollout(unicycle, jnp.zeros(3), jnp.asarray(U))
    np.testing.assert_allclose(X, np_rollout(unicycle, np.zeros(3), U), rtol=0, atol=1e-14)


# ---- nonlinear problems: stationarity and feasibility ---------------------------------------------
@pytest.fixture(scope="module")
def solved():
    out = {}
    for name, (f, n, m, N, x0, goal) in CASES.items():
        cost = paper_cost(n, m, N, goal)
        solver = get_ilqr(f, np.eye(n), n, m, N, tol=1e-12)
        out[name] = (solver.solve(x0, cost, max_iters=200), cost)
    return out


@pytest.mark.parametrize("name", sorted(CASES))
def test_converged_gradient_vanishes(name, solved):
    f, n, m, N, x0, goal = CASES[name]
    res, cost = solved[name]
    assert res.converged and res.status == "converged", res
    assert 1 < res.iterations < 200
    g0 = fd_grad(f, x0, np.zeros((N, m)), cost, np.eye(n))
    g = fd_grad(f, x0, res.u, cost, np.eye(n))
    assert np.linalg.norm(g0) > 1.0  # the initial guess is far from optimal
    assert np.linalg.norm(g) <= 1e-4 * np.linalg.norm(g0), (np.linalg.norm(g), np.linalg.norm(g0))
    # the reported cost is the cost of the returned trajectory, and below the initial one
    assert res.cost == pytest.approx(np_cost(f, x0, res.u, cost, np.eye(n)), rel=1e-12)
    assert res.cost < np_cost(f, x0, np.zeros((N, m)), cost, np.eye(n))


@pytest.mark.parametrize("name", sorted(CASES))
def test_x_is_the_rollout_of_u(name, solved):
    f, n, m, N, x0, goal = CASES[name]
    res, _ = solved[name]
    assert res.x.shape == (N + 1, n) and res.u.shape == (N, m) and res.K.shape == (N, m, n)
    np.testing.assert_array_equal(res.x[0], x0)
    X_jax = np.asarray(jax.jit(lambda U: rollout(f, jnp.asarray(x0), U))(res.u))
    np.testing.assert_array_equal(res.x, X_jax)  # bit for bit: the line search rolled it out
    # numpy's sin/cos differ from XLA's in the last bits; the swing-up amplifies that a little
    np.testing.assert_allclose(res.x, np_rollout(f, x0, res.u), rtol=0, atol=1e-9)


# ---- linear-quadratic: against cvxpy and Riccati -------------------------------------------------------
N_LQ = 30
C_LQ = np.array([[1.0, 0.0]])  # a low-order reference: track the position only


def lq_cost(N=N_LQ):
    t = np.arange(N + 1)
    W = (1.0 + 0.5 * np.sin(t))[:, None, None] * np.ones((N + 1, 1, 1))
    W[-1] = 50.0
    y = np.sin(0.2 * t)[:, None]
    S = np.array([[0.3]])
    c = 0.1 * np.cos(0.3 * np.arange(N))[:, None]
    return TrackingCost(W=W, y=y, S=S, c=c)


@pytest.fixture(scope="module")
def lq_solver():
    return get_ilqr(linear, C_LQ, 2, 1, N_LQ)


def test_lq_matches_cvxpy(lq_solver):
    cost, x0 = lq_cost(), np.array([1.0, -0.5])
    res = lq_solver.solve(x0, cost, max_iters=50)
    assert res.converged and res.iterations <= 2

    X, U = cp.Variable((N_LQ + 1, 2)), cp.Variable((N_LQ, 1))
    cons = [X[0] == x0] + [X[t + 1] == A_LIN @ X[t] + B_LIN @ U[t] for t in range(N_LQ)]
    obj = sum(cost.W[t, 0, 0] * cp.square(C_LQ @ X[t] - cost.y[t]) for t in range(N_LQ + 1))
    obj += sum(cost.S[0, 0] * cp.square(U[t] - cost.c[t]) for t in range(N_LQ))
    prob = cp.Problem(cp.Minimize(cp.sum(obj)), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == cp.OPTIMAL
    np.testing.assert_allclose(res.u, U.value, atol=1e-6)
    np.testing.assert_allclose(res.x, X.value, atol=1e-6)
    assert res.cost == pytest.approx(prob.value, rel=1e-7)


def riccati_gains(A, B, Qs, R):
    """``u_t = K_t x_t`` for ``sum_t x^T Qs[t] x + u^T R u``, by the backward recursion."""
    P = Qs[-1]
    Ks = []
    for t in reversed(range(len(Qs) - 1)):
        K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        P = Qs[t] + A.T @ P @ (A + B @ K)
        P = 0.5 * (P + P.T)
        Ks.append(K)
    return np.array(Ks[::-1])


def test_lq_gains_are_riccati_gains(lq_solver):
    cost = lq_cost()
    res = lq_solver.solve(np.array([0.3, 0.0]), cost, max_iters=50)
    Qs = np.einsum("ai,tab,bj->tij", C_LQ, cost.W, C_LQ)
    np.testing.assert_allclose(res.K, riccati_gains(A_LIN, B_LIN, Qs, cost.S), rtol=1e-9, atol=1e-10)


def test_long_horizon_gain_is_the_dare_gain():
    N, Q, R = 150, np.diag([1.0, 0.2]), np.array([[0.5]])
    P = scipy.linalg.solve_discrete_are(A_LIN, B_LIN, Q, R)
    K_inf = -np.linalg.solve(R + B_LIN.T @ P @ B_LIN, B_LIN.T @ P @ A_LIN)
    cost = TrackingCost(W=np.tile(Q, (N + 1, 1, 1)), y=np.zeros((N + 1, 2)), S=R, c=np.zeros((N, 1)))
    cost.W[-1] = P  # the LQR cost-to-go as terminal cost: every K_t is the stationary gain
    res = ILQR(linear, np.eye(2), 2, 1, N).solve(np.array([1.0, 0.0]), cost, max_iters=5)
    np.testing.assert_allclose(res.K, np.broadcast_to(K_inf, res.K.shape), rtol=1e-8, atol=1e-10)


# ---- compile once --------------------------------------------------------------------------------------
def test_no_recompilation_across_x0_cost_and_max_iters():
    calls = {"traced": 0}

    def counted(x, u, t):
        calls["traced"] += 1  # a Python side effect: runs only while tracing
        return pendulum(x, u, t)

    n, m, N = 2, 1, 15
    solver = ILQR(counted, np.eye(n), n, m, N)
    base = paper_cost(n, m, N, [np.pi, 0.0])
    solver.solve(np.zeros(2), base, max_iters=10)
    traced = calls["traced"]
    assert traced > 0 and solver.traces == 1
    other = TrackingCost(W=3.0 * base.W, y=base.y + 0.1, S=2.0 * base.S, c=base.c + 0.2)
    r1 = solver.solve(np.array([0.2, -0.1]), other, max_iters=200)
    r2 = solver.solve(np.array([0.2, -0.1]), other, u_init=r1.u, max_iters=3)
    r3 = solver.solve(np.array([0.0, 0.0]), base, max_iters=1)
    assert calls["traced"] == traced and solver.traces == 1
    assert solver._solve._cache_size() == 1
    assert r3.iterations == 1 and r2.iterations <= 3 and r1.iterations > 3


def test_composes_inside_an_outer_jit(lq_solver):
    """ilqr_solve with a traced max_iters under an outer jit gives the ILQR answer."""
    cost = lq_cost()

    @jax.jit
    def outer(x0, y, max_iters):
        return ilqr_solve(linear, C_LQ, x0, jnp.zeros((N_LQ, 1)), cost.W, y, cost.S, cost.c, max_iters)

    X, U, K, it, J = outer(jnp.array([1.0, -0.5]), jnp.asarray(cost.y), 20)
    ref = lq_solver.solve(np.array([1.0, -0.5]), cost, max_iters=20)
    np.testing.assert_allclose(U, ref.u, atol=1e-12)
    assert int(it) == ref.iterations
    outer(jnp.array([0.0, 1.0]), jnp.asarray(cost.y) + 1.0, 7)
    assert outer._cache_size() == 1


# ---- scalar systems -------------------------------------------------------------------------------
def test_scalar_system():
    N = 25
    cost = TrackingCost(W=np.ones((N + 1, 1, 1)), y=np.full((N + 1, 1), 1.0), S=np.array([[0.1]]), c=np.zeros((N, 1)))
    solver = ILQR(scalar_sys, np.eye(1), 1, 1, N, tol=1e-12)
    res = solver.solve(np.float64(0.0), cost, u_init=np.zeros(N), max_iters=100)  # 0-d x0, [N] u
    assert res.converged
    assert res.x.shape == (N + 1, 1) and res.u.shape == (N, 1) and res.K.shape == (N, 1, 1)
    g = fd_grad(scalar_sys, np.zeros(1), res.u, cost, np.eye(1))
    g0 = fd_grad(scalar_sys, np.zeros(1), np.zeros((N, 1)), cost, np.eye(1))
    assert np.linalg.norm(g) <= 1e-6 * np.linalg.norm(g0)
    np.testing.assert_allclose(res.x, np_rollout(scalar_sys, np.zeros(1), res.u), atol=1e-13)


# ---- the ADMM layer and the baseline ---------------------------------------------------------------------
def unicycle_problem(N=20) -> Problem:
    Q = np.tile(0.1 * np.eye(3), (N + 1, 1, 1))
    Q[-1] = 1000.0 * np.eye(3)
    goal = np.array([3.0, 2.0, 0.0])
    return Problem(
        name="unicycle-test", dynamics=unicycle, x0=np.zeros(3), horizon=N, m=2, C=np.eye(3), Q=Q,
        goal_ref=np.tile(goal, (N + 1, 1)), R=0.01 * np.eye(2), u_ref=np.zeros(2), goal=goal,
        goal_index=(0, 1, 2),
    )


def test_baseline_and_tracker_share_one_compile():
    p = unicycle_problem()
    base = solve_ilqr_baseline(p, max_iters=200)
    assert base.converged and base.cost == pytest.approx(p.cost(base.x, base.u), rel=1e-12)
    assert p.terminal_error(base.x[-1]) < 0.1

    tracker = ILQRTracker(p, max_iters=10)
    assert tracker.solver is get_ilqr(p.dynamics, p.C, 3, 2, 20)
    r = np.tile(np.array([3.0, 2.0, 0.0]), (21, 1)) * np.linspace(0, 1, 21)[:, None]
    v = np.zeros((21, 3))
    out = tracker.track(p.x0, r, v, rho=10.0, u_init=base.u)
    assert isinstance(out.gains, ILQRGains) and out.gains.K.shape == (20, 2, 3)
    assert 1 <= out.iterations <= 10 and out.u.shape == (20, 2)
    # it minimises the ADMM tracking cost: better than where it started
    cost = admm_tracking_cost(p, r, v, 10.0)
    assert cost.value(out.x, out.u, p.C) < cost.value(base.x, base.u, p.C)
    out_a = tracker.track(p.x0, r, v, rho=10.0, a=np.zeros((20, 2)), w=np.zeros((20, 2)))
    assert out_a.u.shape == (20, 2)
    assert tracker.solver.traces == 1


# ---- bad input ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_solver():
    return get_ilqr(linear, C_LQ, 2, 1, N_LQ)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_iters": 0}, r"max_iters=0 must be an integer >= 1"),
        ({"max_iters": 2.5}, r"max_iters=2.5"),
        ({"x0": np.zeros(3)}, r"x0 has shape \(3,\), expected \(2,\)"),
        ({"u_init": np.zeros((N_LQ, 2))}, r"u_init has shape \(30, 2\), expected \(30, 1\)"),
        ({"u_init": np.zeros(N_LQ + 1)}, r"u_init has shape"),
    ],
)
def test_bad_solve_arguments_raise(small_solver, kwargs, match):
    args = {"x0": np.zeros(2), "cost": lq_cost(), "max_iters": 5, **kwargs}
    with pytest.raises(ValueError, match=match):
        small_solver.solve(**args)


def test_bad_cost_shape_raises(small_solver):
    cost = lq_cost()
    bad = TrackingCost(W=cost.W[:-1], y=cost.y, S=cost.S, c=cost.c)
    with pytest.raises(ValueError, match=r"cost.W has shape \(30, 1, 1\), expected \(31, 1, 1\)"):
        small_solver.solve(np.zeros(2), bad)


@pytest.mark.parametrize(
    "opts, match",
    [
        ({"tol": -1.0}, r"tol=-1.0 .* >= 0"),
        ({"reg_factor": 1.0}, r"reg_factor=1.0 .* > 1"),
        ({"reg_min": 0.0}, r"reg_min=0.0"),
        ({"reg_min": 1.0, "reg_max": 0.1}, r"reg_max=0.1 is below reg_min=1.0"),
        ({"alphas": ()}, r"alphas=\(\) must be a non-empty"),
        ({"alphas": (1.0, 2.0)}, r"step sizes in \(0, 1\]"),
        ({"unroll": 0}, r"unroll=0"),
        ({"tolerance": 1e-3}, r"unknown iLQR option\(s\) \['tolerance'\]"),
    ],
)
def test_bad_options_raise(opts, match):
    with pytest.raises(ValueError, match=match):
        ILQR(linear, np.eye(2), 2, 1, 5, **opts)


def test_ilqr_solve_checks_shapes_at_trace_time():
    cost = lq_cost(5)
    with pytest.raises(ValueError, match=r"U0 has shape \(5,\)"):
        ilqr_solve(linear, C_LQ, jnp.zeros(2), jnp.zeros(5), cost.W, cost.y, cost.S, cost.c, 3)
    with pytest.raises(ValueError, match=r"max_iters=0"):
        ilqr_solve(linear, C_LQ, jnp.zeros(2), jnp.zeros((5, 1)), cost.W, cost.y, cost.S, cost.c, 0)
    with pytest.raises(ValueError, match=r"dynamics\(x, u, t\) returned shape \(3,\)"):
        ilqr_solve(lambda x, u, t: jnp.zeros(3), C_LQ, jnp.zeros(2), jnp.zeros((5, 1)), cost.W, cost.y,
                   cost.S, cost.c, 3)


def test_lqr_backward_flags_indefinite_quu():
    """A negative input weight makes Q_uu indefinite: ok is False; mu large enough restores it."""
    N, n, m = 3, 2, 1
    A = jnp.tile(jnp.asarray(A_LIN), (N, 1, 1))
    B = jnp.tile(jnp.asarray(B_LIN), (N, 1, 1))
    X, U = jnp.zeros((N + 1, n)), jnp.zeros((N, m))
    Qxx, qx, Ruu, ru = quadratize(jnp.eye(n), jnp.zeros((N + 1, n, n)), jnp.zeros((N + 1, n)),
                                  -jnp.eye(m), jnp.ones((N, m)), X, U)
    assert not bool(lqr_backward(A, B, Qxx, qx, Ruu, ru, 0.0)[3])
    assert bool(lqr_backward(A, B, Qxx, qx, Ruu, ru, 10.0)[3])


def test_no_decrease_at_max_regularisation_stops_the_solve():
    """Rule 3: every step from U0 = 0 gives a NaN state, so no step size ever lowers the cost;
    mu climbs 0, 1e-6, ..., 1e-2 = reg_max and the failure there ends the solve."""

    def poisoned(x, u, t):
        return x + u + jnp.where(u == 0.0, 0.0, jnp.nan)

    N = 5
    cost = TrackingCost(W=np.ones((N + 1, 1, 1)), y=np.ones((N + 1, 1)), S=np.eye(1), c=np.ones((N, 1)))
    res = ILQR(poisoned, np.eye(1), 1, 1, N, reg_max=1e-2).solve(np.zeros(1), cost, max_iters=50)
    assert res.status == "no_decrease" and not res.converged
    assert res.iterations == 6  # failures at mu = 0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2
    np.testing.assert_array_equal(res.u, 0.0)  # nothing accepted: the initial guess stands
    assert res.cost == pytest.approx(cost.value(res.x, res.u, np.eye(1)))
