"""The dual layer (eq. 6c): update, residual definitions, residual balancing."""

import numpy as np
import pytest

from lca_ros.core.dual import DualLayer, balanced_rho, dual_residual, primal_residual


def test_update_and_residuals_follow_their_definitions():
    rng = np.random.default_rng(0)
    Cx, r, r_old = rng.normal(size=(3, 6, 2))
    u, a, a_old = rng.normal(size=(3, 5, 2))
    layer = DualLayer(np.zeros((6, 2)), np.zeros((5, 2)), 4.0, r_old, a_old, balance=False)
    upd = layer.step(Cx, r, u, a)
    np.testing.assert_allclose(upd.v, Cx - r)
    np.testing.assert_allclose(upd.w, u - a)
    assert upd.primal_residual == pytest.approx(np.sum((Cx - r) ** 2) + np.sum((u - a) ** 2))
    assert upd.dual_residual == pytest.approx(16.0 * (np.sum((r - r_old) ** 2) + np.sum((a - a_old) ** 2)))
    assert not upd.converged
    # the next step measures the change from this r
    upd2 = layer.step(Cx, r, u, a)
    assert upd2.dual_residual == pytest.approx(0.0)
    np.testing.assert_allclose(upd2.v, 2 * (Cx - r))


def test_converged_needs_both_residuals_under_tol():
    r = np.ones((3, 1))
    layer = DualLayer(np.zeros((3, 1)), None, 1.0, r - 1.0, tol=1e-2, balance=False)
    upd = layer.step(r, r)  # primal 0, dual = 3 (r moved by 1 at 3 points)
    assert upd.primal_residual == 0.0 and upd.dual_residual == pytest.approx(3.0)
    assert not upd.converged
    assert layer.step(r, r).converged


def test_residual_balancing_boyd_3_13_and_dual_rescaling():
    assert balanced_rho(2.0, primal_sq=101.0**2, dual_sq=10.0**2) == 4.0  # ||r|| > 10 ||s||
    assert balanced_rho(2.0, primal_sq=1.0, dual_sq=11.0**2) == 1.0       # ||s|| > 10 ||r||
    assert balanced_rho(2.0, primal_sq=5.0, dual_sq=5.0) == 2.0
    r_old = np.zeros((2, 1))
    layer = DualLayer(np.zeros((2, 1)), None, 8.0, r_old, tol=1e-12)
    Cx, r = np.full((2, 1), 10.0), np.zeros((2, 1))  # large primal, zero dual residual
    upd = layer.step(Cx, r)
    assert upd.rho == 16.0
    np.testing.assert_allclose(upd.v * upd.rho, (Cx - r) * 8.0)  # unscaled multiplier kept


def test_functions_trace_under_jax():
    import jax
    import jax.numpy as jnp

    f = jax.jit(lambda a, b: (primal_residual(a, b), dual_residual(2.0, a, b), balanced_rho(1.0, 4.0, 0.01, xp=jnp)))
    p, d, rho = f(jnp.ones((3, 2)), jnp.zeros((3, 2)))
    assert float(p) == 6.0 and float(d) == 24.0 and float(rho) == 2.0


@pytest.mark.parametrize("kwargs, match", [({"rho": 0.0}, "rho must be positive"), ({"tol": -1.0}, "tol must be positive")])
def test_bad_settings_raise(kwargs, match):
    base = {"rho": 1.0, "tol": 1e-2}
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        DualLayer(np.zeros((2, 1)), None, base["rho"], np.zeros((2, 1)), tol=base["tol"])


def test_input_reference_requires_u_and_a():
    layer = DualLayer(np.zeros((2, 1)), np.zeros((1, 1)), 1.0, np.zeros((2, 1)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="pass u and a"):
        layer.step(np.zeros((2, 1)), np.zeros((2, 1)))


def test_stall_is_flagged_after_stall_iters_without_progress():
    layer = DualLayer(np.zeros((2, 1)), None, 1.0, np.zeros((2, 1)), balance=False, stall_iters=3)
    Cx, r = np.ones((2, 1)), np.zeros((2, 1))  # a residual that never shrinks
    flags = [layer.step(Cx, r).stalled for _ in range(5)]
    assert flags == [False, False, False, True, True]
    layer = DualLayer(np.zeros((2, 1)), None, 1.0, np.zeros((2, 1)), balance=False, stall_iters=3)
    flags = [layer.step(Cx * 0.5**k, r).stalled for k in range(6)]  # halving: progress every step
    assert not any(flags)
