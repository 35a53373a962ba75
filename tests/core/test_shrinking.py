"""Shrinking horizon (lca_ros.core.shrinking): the remaining steps to the final time, shapes fixed."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lca_ros import api
from lca_ros.core import fused, shrinking
from lca_ros.core.admm import DualStart, solve_admm


def _problem(name, **overrides):
    return api.resolve(name, overrides=overrides).problem


def test_advance_keeps_every_cost_and_constraint_at_its_original_step():
    p = _problem("unicycle-corridor")
    k, N = 7, p.N
    q = shrinking.advance(p, k, x0=[0.5, 0.5, 0.0])
    assert q.N == N and np.shape(q.Q) == np.shape(p.Q) and np.shape(q.goal_ref) == np.shape(p.goal_ref)
    np.testing.assert_array_equal(q.Q[: N - k + 1], p.Q[k:])          # the terminal weight at index N - k
    assert np.all(q.Q[N - k + 1:] == 0)                                # past the final time: masked
    for c0, c1 in zip(p.state_constraints, q.state_constraints):
        assert c1.steps == tuple(t - k for t in c0.steps if t >= k)
    assert shrinking.final_index(N, k) == N - k
    np.testing.assert_array_equal(q.x0, [0.5, 0.5, 0.0])


@pytest.mark.parametrize("k", [-1, 20, 2.5])
def test_advance_refuses_a_start_outside_the_horizon(k):
    with pytest.raises(ValueError, match="0..19"):
        shrinking.advance(_problem("unicycle"), k)


def test_the_tail_of_the_optimal_plan_is_the_shrinking_re_solve():
    """Principle of optimality (linear2d, a convex QP): re-solved from the plan's own state at
    step k, the remaining steps are the original plan's tail. A receding re-solve is not."""
    p = _problem("linear2d", tol=1e-10, max_iters=5000)
    opts = api.resolve("linear2d", overrides={"tol": 1e-10, "max_iters": 5000}).options
    full = solve_admm(p, opts)
    k = 6
    tail = solve_admm(shrinking.advance(p, k, full.x[k]), opts)
    np.testing.assert_allclose(tail.x[: p.N - k + 1], full.x[k:], atol=1e-3)
    np.testing.assert_allclose(tail.u[: p.N - k], full.u[k:], atol=1e-3)
    receding = solve_admm(p.replace(x0=full.x[k]), opts)
    assert np.max(np.abs(receding.x[: p.N - k + 1] - full.x[k:])) > 0.1


def test_shrinking_re_solves_never_recompile():
    """Every re-solve of the fused loop (nonlinear, corridor bounds) at a new start step reuses
    the one compiled loop: the jitted function's cache holds one entry after all of them."""
    p = _problem("unicycle-corridor")
    opts = dataclasses.replace(api.resolve("unicycle-corridor").options, max_iters=30)
    key, _ = fused._setup(p, opts)
    jitted = fused._compiled(key)
    res = solve_admm(p, opts)
    before = jitted._cache_size()
    start = DualStart(res.v, res.w, res.rho)
    for k in range(1, 12, 2):
        q = shrinking.advance(p, k, res.x[k] + 0.01)
        assert fused._setup(q, opts)[0] == key
        res_k = solve_admm(q, opts, u_init=np.concatenate([res.u[k:], np.repeat(res.u[-1:], k, 0)]),
                           dual_start=shrinking.shifted_duals(start, k))
        assert np.all(np.isfinite(res_k.x))
    assert before == 1 and jitted._cache_size() == 1


def test_shifted_duals_move_every_multiplier_with_its_step():
    v = np.arange(6.0).reshape(6, 1)
    out = shrinking.shifted_duals(DualStart(v, None, 2.0), 2)
    np.testing.assert_array_equal(out.v[:, 0], [2, 3, 4, 5, 5, 5])
    assert out.rho == 2.0 and out.w is None
    receding = DualStart(v, None, 2.0).shifted(2)  # the receding horizon keeps v_N last
    np.testing.assert_array_equal(receding.v[:, 0], [2, 3, 4, 4, 4, 5])


def test_a_cart_pole_re_solve_from_a_perturbed_state_still_ends_at_the_goal():
    p = _problem("cartpole-rk4")
    opts = api.resolve("cartpole-rk4").options
    full = solve_admm(p, opts)
    k = 20
    q = shrinking.advance(p, k, full.x[k] + np.array([0.05, 0.05, 0.0, 0.0]))
    res = solve_admm(q, opts, u_init=np.concatenate([full.u[k:], np.repeat(full.u[-1:], k, 0)]))
    assert p.terminal_error(res.x[shrinking.final_index(p.N, k)]) < 0.1
