"""The exact linear feedback layer (paper eqs. 7b, 8-14): 2DOF law vs. the QP solved directly."""

from __future__ import annotations

import cvxpy as cp
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

from lca_ros.core.problem import Problem
from lca_ros.core.tracker.cost import LinearGains, TrackResult
from lca_ros.core.tracker.lqr import LQRTracker, apply_2dof, lookahead, rollout_2dof

A2 = np.array([[1.0, 1.0], [0.0, 1.0]])  # paper eq. (19)
B2 = np.eye(2)


def make_problem(A, B, N, R=None, u_ref=None, C=None) -> Problem:
    A, B = np.asarray(A, float), np.asarray(B, float)
    n, m = B.shape
    C = np.eye(n) if C is None else np.asarray(C, float)
    q = C.shape[0]
    Aj, Bj = jnp.asarray(A), jnp.asarray(B)
    return Problem(
        name="lqr-test",
        dynamics=lambda x, u, t: Aj @ x + Bj @ u,
        x0=np.zeros(n),
        horizon=N,
        m=m,
        C=C,
        Q=np.broadcast_to(np.eye(q), (N + 1, q, q)).copy(),
        goal_ref=np.zeros((N + 1, q)),
        R=1e-3 * np.eye(m) if R is None else np.asarray(R, float),
        u_ref=np.zeros(m) if u_ref is None else np.asarray(u_ref, float),
        goal=np.zeros(n),
        goal_index=tuple(range(n)),
        A=A,
        B=B,
    )


def random_system(rng, n=3, m=2):
    A = np.eye(n) + 0.3 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, m))
    L = rng.normal(size=(m, m))
    R = L @ L.T + 0.1 * np.eye(m)
    return A, B, R


def direct_qp(p: Problem, x0, r, v, rho, a=None, w=None) -> np.ndarray:
    """The tracking subproblem (eq. 7b, with eq. 22 when ``a`` is given), solved by CLARABEL."""
    N, n, m = p.N, p.n, p.m
    A, B, R = p.A, p.B, p.R
    x = cp.Variable((N + 1, n))
    u = cp.Variable((N, m))
    Lr = np.linalg.cholesky(R)
    obj = rho / 2 * cp.sum_squares(x - r + v) + cp.sum_squares((u - p.u_ref[None, :]) @ Lr)
    if a is not None:
        obj += rho / 2 * cp.sum_squares(u - a + w)
    cons = [x[0] == x0] + [x[t + 1] == A @ x[t] + B @ u[t] for t in range(N)]
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-14, tol_gap_rel=1e-14, tol_feas=1e-14, max_iter=500)
    assert prob.status == "optimal"
    return np.asarray(u.value)


def rel(a, b) -> float:
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


def decomposed_u(gains: LinearGains, x, r) -> np.ndarray:
    """``u_t = -K_fb e_t - K_ff mu_t - nu_t`` evaluated with explicit ``mu_t`` (eq. 14)."""
    N = gains.nu.shape[0]
    return np.array(
        [-gains.K_fb[t] @ (x[t] - r[t]) - gains.K_ff[t] @ lookahead(r, t) - gains.nu[t] for t in range(N)]
    )


CASES = [
    ("linear2d", False, False),
    ("linear2d", True, False),
    ("linear2d", False, True),
    ("linear2d", True, True),
    ("random3x2", False, True),
    ("random3x2", True, True),
]


@pytest.mark.parametrize("system,use_a,nonzero_uref", CASES)
@pytest.mark.parametrize("seed", [0, 1])
def test_2dof_law_reproduces_direct_qp(system, use_a, nonzero_uref, seed):
    rng = np.random.default_rng(100 * seed + 7)
    if system == "linear2d":
        A, B, R, N = A2, B2, 1e-3 * np.eye(2), 20
    else:
        A, B, R = random_system(rng)
        N = 15
    n, m = B.shape
    u_ref = rng.normal(size=m) if nonzero_uref else None
    p = make_problem(A, B, N, R=R, u_ref=u_ref)
    r = 2 * rng.normal(size=(N + 1, n))
    v = rng.normal(size=(N + 1, n))
    x0 = rng.normal(size=n)
    rho = float(np.exp(rng.uniform(np.log(0.1), np.log(50.0))))
    a = rng.normal(size=(N, m)) if use_a else None
    w = rng.normal(size=(N, m)) if use_a else None

    res = LQRTracker(p).track(x0, r, v, rho, a=a, w=w)
    assert isinstance(res, TrackResult) and res.iterations == 1
    g = res.gains
    assert g.K_fb.shape == (N, m, n) and g.K_ff.shape == (N, m, (N + 1) * n) and g.nu.shape == (N, m)

    u_qp = direct_qp(p, x0, r, v, rho, a, w)
    assert rel(res.u, u_qp) < 1e-8
    # the law, evaluated on its own rollout with explicit mu_t, is the same u
    assert rel(decomposed_u(g, res.x, r), u_qp) < 1e-8
    # the rollout obeys the dynamics from x0
    assert np.allclose(res.x[0], x0)
    assert np.allclose(res.x[1:], res.x[:-1] @ A.T + res.u @ B.T, atol=1e-12)


def test_apply_and_rollout_2dof_match_track():
    rng = np.random.default_rng(3)
    N = 20
    p = make_problem(A2, B2, N)
    r, v, x0 = rng.normal(size=(N + 1, 2)), rng.normal(size=(N + 1, 2)), rng.normal(size=2)
    res = LQRTracker(p).track(x0, r, v, 2.0)
    x, u = rollout_2dof(A2, B2, res.gains, r, x0)
    assert np.allclose(x, res.x, atol=1e-13) and np.allclose(u, res.u, atol=1e-13)
    for t in (0, 7, N - 1):
        assert np.allclose(apply_2dof(res.gains, r, t, res.x[t]), res.u[t], atol=1e-13)
    # off the optimal trajectory the feedback acts: u changes by -K_fb dx
    dx = np.array([0.3, -0.2])
    du = apply_2dof(res.gains, r, 5, res.x[5] + dx) - res.u[5]
    assert np.allclose(du, -res.gains.K_fb[5] @ dx, atol=1e-13)
    assert np.linalg.norm(du) > 1e-3


@pytest.mark.parametrize("rho", [0.5, 4.0])
def test_K_fb_converges_to_dare_gain(rho):
    N = 60
    R = 1e-3 * np.eye(2)
    K = LQRTracker(make_problem(A2, B2, N, R=R)).riccati(rho).K_fb[0]
    Qx = 0.5 * rho * np.eye(2)
    P = scipy.linalg.solve_discrete_are(A2, B2, Qx, R)
    K_dare = np.linalg.solve(R + B2.T @ P @ B2, B2.T @ P @ A2)
    assert rel(K, K_dare) < 1e-9
    # the e-block of the augmented P is the ordinary Riccati matrix
    P0 = LQRTracker(make_problem(A2, B2, N, R=R)).riccati(rho).P0
    assert rel(P0[:2, :2], P) < 1e-9


def test_K_fb_converges_to_dare_gain_random_system():
    rng = np.random.default_rng(11)
    A = np.array([[0.9, 0.5, 0.0], [0.0, 1.05, 0.3], [0.1, 0.0, 0.8]])
    B, R = rng.normal(size=(3, 2)), np.diag([0.5, 2.0])
    rho = 1.5
    K = LQRTracker(make_problem(A, B, 120, R=R)).riccati(rho).K_fb[0]
    P = scipy.linalg.solve_discrete_are(A, B, 0.5 * rho * np.eye(3), R)
    assert rel(K, np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)) < 1e-8


def test_riccati_is_cached_per_rho():
    rng = np.random.default_rng(5)
    N = 20
    tr = LQRTracker(make_problem(A2, B2, N))
    r, v, x0 = rng.normal(size=(N + 1, 2)), rng.normal(size=(N + 1, 2)), rng.normal(size=2)
    assert tr.riccati_solves == 0
    r1 = tr.track(x0, r, v, 2.0)
    assert tr.riccati_solves == 1
    r2 = tr.track(x0 + 1.0, 2 * r, -v, 2.0)  # new r, v, x0, same rho: no new Riccati solve
    assert tr.riccati_solves == 1
    assert r2.gains.K_fb is r1.gains.K_fb and r2.gains.K_ff is r1.gains.K_ff
    tr.track(x0, r, v, 3.0)  # new rho
    assert tr.riccati_solves == 2
    a = rng.normal(size=(N, 2))
    tr.track(x0, r, v, 3.0, a=a, w=np.zeros((N, 2)))  # input reference changes S
    assert tr.riccati_solves == 3
    tr.track(x0, r, v, 2.0)  # back to a cached rho
    assert tr.riccati_solves == 3
    # cached answer equals a fresh solve
    fresh = LQRTracker(make_problem(A2, B2, N)).track(x0 + 1.0, 2 * r, -v, 2.0)
    assert np.allclose(fresh.u, r2.u, rtol=0, atol=1e-13)


@pytest.mark.parametrize("use_a", [False, True])
def test_feedforward_and_coordination_are_separated(use_a):
    rng = np.random.default_rng(9)
    N = 20
    p = make_problem(A2, B2, N, u_ref=np.array([0.4, -0.7]))
    tr = LQRTracker(p)
    rho = 1.3
    a = rng.normal(size=(N, 2)) if use_a else None
    w = rng.normal(size=(N, 2)) if use_a else None
    r1, r2 = rng.normal(size=(2, N + 1, 2))
    v1, v2 = rng.normal(size=(2, N + 1, 2))
    x0 = rng.normal(size=2)
    g11 = tr.track(x0, r1, v1, rho, a=a, w=w).gains
    g21 = tr.track(-x0, r2, v1, rho, a=a, w=w).gains
    g12 = tr.track(x0, r1, v2, rho, a=a, w=w).gains
    # nu depends on v (and u_ref, a, w), not on r or x0
    assert np.allclose(g11.nu, g21.nu, rtol=0, atol=1e-14)
    assert not np.allclose(g11.nu, g12.nu)
    # K_ff mu depends on r, not on v
    ff = lambda g, r: np.array([g.K_ff[t] @ lookahead(r, t) for t in range(N)])
    assert np.allclose(ff(g11, r1), ff(g12, r1), rtol=0, atol=1e-14)
    assert not np.allclose(ff(g11, r1), ff(g21, r2))
    # nu is affine in v: the v-part is linear
    g0 = tr.track(x0, r1, np.zeros((N + 1, 2)), rho, a=a, w=w).gains
    g3 = tr.track(x0, r1, 3 * v1, rho, a=a, w=w).gains
    assert np.allclose(g3.nu - g0.nu, 3 * (g11.nu - g0.nu), atol=1e-12)


def test_zero_v_and_feasible_reference_is_tracked_exactly():
    """If r is a trajectory of the plant from x0 with u = u_ref and v = 0, the optimum is u = u_ref."""
    N = 20
    u_ref = np.array([0.2, -0.1])
    p = make_problem(A2, B2, N, u_ref=u_ref)
    x0 = np.array([1.0, -0.5])
    r = np.empty((N + 1, 2))
    r[0] = x0
    for t in range(N):
        r[t + 1] = A2 @ r[t] + B2 @ u_ref
    res = LQRTracker(p).track(x0, r, np.zeros((N + 1, 2)), 2.0)
    assert np.allclose(res.u, u_ref, atol=1e-10) and np.allclose(res.x, r, atol=1e-10)


def test_low_order_reference_rejected():
    p = make_problem(A2, B2, 10, C=np.array([[1.0, 0.0]]))
    with pytest.raises(ValueError, match="full-order reference"):
        LQRTracker(p)


def test_augmented_system_propagates_error_and_lookahead():
    """z_{t+1} = Abar z_t + Bbar u_t with z_t = (x_t - r_t, mu_t) (eq. 9, F of size n x n(N+2))."""
    from lca_ros.core.tracker.lqr import augmented_system

    rng = np.random.default_rng(4)
    A, B, _ = random_system(rng)
    N, (n, m) = 6, B.shape
    Abar, Bbar = augmented_system(A, B, N)
    assert Abar.shape == (n * (N + 2), n * (N + 2)) and Bbar.shape == (n * (N + 2), m)
    r, u = rng.normal(size=(N + 1, n)), rng.normal(size=(N, m))
    x = np.empty((N + 1, n))
    x[0] = rng.normal(size=n)
    for t in range(N):
        x[t + 1] = A @ x[t] + B @ u[t]
    z = lambda t: np.concatenate([x[t] - r[t], lookahead(r, t)])
    for t in range(N):
        assert np.allclose(Abar @ z(t) + Bbar @ u[t], z(t + 1), atol=1e-12)
