"""Stochastic linear systems (paper sec. 3.2, eqs. 15-18): LQR gain, covariance, rollouts."""

from __future__ import annotations

import cvxpy as cp
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg

import lca_ros._jax  # noqa: F401  (float64 before any tracing)
from lca_ros.core.problem import Problem
from lca_ros.core.stochastic import (
    closed_loop_rollouts,
    expected_cost,
    lqr_gain,
    open_loop_rollouts,
    propagate_covariance,
)

A = np.array([[1.0, 1.0], [0.0, 1.0]])  # paper eq. (19)
B = np.eye(2)
H = 0.1 * np.eye(2)
R = 1e-3 * np.eye(2)
N = 20
N_ROLLOUTS = 4000  # cost comparison
N_COV = 10000  # covariance checks: max over 20 steps of the relative error is ~5% at this size


def circle(N=N, omega=0.5):
    t = np.arange(N + 1)
    return np.stack([2 * np.cos(omega * t), 2 * np.sin(omega * t)], axis=1)


def linear_problem() -> Problem:
    s = circle()
    Aj, Bj = jnp.asarray(A), jnp.asarray(B)
    return Problem(
        name="linear2d-noisy",
        dynamics=lambda x, u, t: Aj @ x + Bj @ u,
        x0=np.zeros(2),
        horizon=N,
        m=2,
        C=np.eye(2),
        Q=np.broadcast_to(np.eye(2), (N + 1, 2, 2)).copy(),
        goal_ref=s,
        R=R,
        u_ref=np.zeros(2),
        goal=s[-1],
        goal_index=(0, 1),
        A=A,
        B=B,
        H=H,
    )


@pytest.fixture(scope="module")
def nominal():
    """Deterministic optimum: min sum_t ||x_t - s_t||^2 + sum_t u_t^T R u_t, x0 = 0 (direct QP)."""
    s = circle()
    x = cp.Variable((N + 1, 2))
    u = cp.Variable((N, 2))
    obj = cp.sum_squares(x - s) + 1e-3 * cp.sum_squares(u)
    cons = [x[0] == 0] + [x[t + 1] == A @ x[t] + B @ u[t] for t in range(N)]
    prob = cp.Problem(cp.Minimize(obj), cons)
    prob.solve(solver="CLARABEL", tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal"
    return np.asarray(x.value), np.asarray(u.value)


def riccati_fixed_point(A, B, Q, R, iters=20000, tol=1e-14):
    P = Q.copy()
    for _ in range(iters):
        K = np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
        Pn = Q + A.T @ P @ (A - B @ K)
        Pn = 0.5 * (Pn + Pn.T)
        if np.linalg.norm(Pn - P) <= tol * np.linalg.norm(P):
            P = Pn
            break
        P = Pn
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


@pytest.mark.parametrize(
    "system",
    ["paper", "random"],
)
def test_lqr_gain_matches_dare_and_riccati_iteration(system):
    if system == "paper":
        Aa, Bb, Qx, Rr = A, B, np.eye(2), R
    else:
        rng = np.random.default_rng(2)
        Aa = np.array([[1.02, 0.3, 0.0], [0.0, 0.95, 0.2], [0.1, 0.0, 0.9]])
        Bb = rng.normal(size=(3, 2))
        Qx = np.diag([1.0, 0.5, 2.0])
        Rr = np.diag([0.3, 1.5])
    K = lqr_gain(Aa, Bb, Qx, Rr)
    P = scipy.linalg.solve_discrete_are(Aa, Bb, Qx, Rr)
    K_dare = np.linalg.solve(Rr + Bb.T @ P @ Bb, Bb.T @ P @ Aa)
    assert np.allclose(K, K_dare, rtol=1e-12, atol=1e-12)
    K_iter = riccati_fixed_point(Aa, Bb, Qx, Rr)
    assert np.linalg.norm(K - K_iter) / np.linalg.norm(K_iter) < 1e-9
    # stabilising
    assert np.max(np.abs(np.linalg.eigvals(Aa - Bb @ K))) < 1


def test_propagate_covariance_recursion():
    K = lqr_gain(A, B, np.eye(2), 10.0 * np.eye(2))  # a weak gain: Sigma_t is not just H H^T
    Sig = propagate_covariance(A, B, K, H, N)
    assert Sig.shape == (N + 1, 2, 2) and np.all(Sig[0] == 0)
    assert np.allclose(Sig[1], H @ H.T)
    Acl = A - B @ K
    assert np.allclose(Sig[2], Acl @ H @ H.T @ Acl.T + H @ H.T)
    # converges to the discrete Lyapunov solution
    Sig_long = propagate_covariance(A, B, K, H, 500)
    assert np.allclose(Sig_long[-1], scipy.linalg.solve_discrete_lyapunov(Acl, H @ H.T), rtol=1e-9)
    # nonzero Sigma0 as a scalar
    assert np.allclose(propagate_covariance(A, B, K, H, 1, Sigma0=2.0)[1], 2 * Acl @ Acl.T + H @ H.T)


def emp_cov(dx):
    """Per-step empirical covariance of ``dx: [n_rollouts, N+1, n]`` about its sample mean."""
    d = dx - dx.mean(axis=0, keepdims=True)
    return np.einsum("kti,ktj->tij", d, d) / (dx.shape[0] - 1)


@pytest.mark.parametrize("R_fb", [1e-3, 10.0])
def test_empirical_covariance_matches_propagation(nominal, R_fb):
    xd, ud = nominal
    K = lqr_gain(A, B, np.eye(2), R_fb * np.eye(2))
    xs, us = closed_loop_rollouts(A, B, H, xd, ud, K, N_COV, seed=1234)
    assert xs.shape == (N_COV, N + 1, 2) and us.shape == (N_COV, N, 2)
    assert np.allclose(xs[:, 0], xd[0])
    # the law: u_t = u^d_t - K (x_t - x^d_t)
    assert np.allclose(us, ud[None] - np.einsum("ij,ktj->kti", K, xs[:, :-1] - xd[None, :-1]))
    Sig = propagate_covariance(A, B, K, H, N)
    C = emp_cov(xs - xd[None])
    for t in range(1, N + 1):
        err = np.linalg.norm(C[t] - Sig[t]) / np.linalg.norm(Sig[t])
        assert err < 0.10, f"step {t}: relative Frobenius error {err:.3f}"
    # zero-mean deviation (x = x^d + x^s, E x^s = 0)
    se = np.sqrt(np.einsum("tii->ti", Sig)[1:] / N_COV)
    assert np.all(np.abs((xs - xd[None]).mean(axis=0)[1:]) < 5 * se)


def test_open_loop_covariance_grows_and_matches_K0(nominal):
    xd, ud = nominal
    xs, us = open_loop_rollouts(A, B, H, xd, ud, N_COV, seed=99)
    assert np.allclose(us, ud[None])
    Sig = propagate_covariance(A, B, np.zeros((2, 2)), H, N)
    C = emp_cov(xs - xd[None])
    assert np.linalg.norm(C[-1] - Sig[-1]) / np.linalg.norm(Sig[-1]) < 0.10
    assert np.trace(Sig[-1]) > 50 * np.trace(H @ H.T)  # the double integrator accumulates noise


def test_closed_loop_expected_cost_below_open_loop(nominal):
    p = linear_problem()
    xd, ud = nominal
    K = lqr_gain(A, B, np.eye(2), R)  # K_LQR for the cost matrices (C_x, R) = (I, R)
    xc, uc = closed_loop_rollouts(A, B, H, xd, ud, K, N_ROLLOUTS, seed=7)
    xo, uo = open_loop_rollouts(A, B, H, xd, ud, N_ROLLOUTS, seed=7)
    J_nom = p.cost(xd, ud)
    J_cl, J_ol = expected_cost(p, xc, uc), expected_cost(p, xo, uo)
    assert J_nom < J_cl < J_ol
    # E J = J(x^d, u^d) + sum_t tr(Q Sigma_t) + sum_t tr(R K Sigma_t K^T)
    Sig = propagate_covariance(A, B, K, H, N)
    J_pred = J_nom + np.einsum("tii->", Sig) + np.einsum("ij,tjk,ik->", R @ K, Sig[:-1], K)
    assert abs(J_cl - J_pred) < 0.05 * (J_pred - J_nom)


def test_same_seed_same_noise(nominal):
    xd, ud = nominal
    K = lqr_gain(A, B, np.eye(2), R)
    x1, _ = closed_loop_rollouts(A, B, H, xd, ud, K, 10, seed=3)
    x2, _ = closed_loop_rollouts(A, B, H, xd, ud, K, 10, seed=3)
    x3, _ = closed_loop_rollouts(A, B, H, xd, ud, K, 10, seed=4)
    assert np.array_equal(x1, x2) and not np.allclose(x1, x3)
