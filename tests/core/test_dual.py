"""The dual layer (eq. 6c): update, residual definitions, residual balancing."""

import numpy as np
import pytest

from lca_ros.core.dual import DualLayer, DualSettings, balanced_rho, dual_residual, primal_residual
from lca_ros.core.options import ADMMOptions


def make_layer(v0, w0, rho, r0, a0=None, stall_iters=None, balance=True, **options):
    """A dual layer whose settings come from ADMMOptions (residual balancing, no relaxation unless
    asked: the rule these hand-made cases are written for)."""
    opts = ADMMOptions(**{"rho": rho, "rho_rule": "balance", "relax": 1.0, "balance_rho": balance, **options})
    return DualLayer(v0, w0, rho, r0, a0, DualSettings.of(opts, stall_iters))


def test_update_and_residuals_follow_their_definitions():
    rng = np.random.default_rng(0)
    Cx, r, r_old = rng.normal(size=(3, 6, 2))
    u, a, a_old = rng.normal(size=(3, 5, 2))
    layer = make_layer(np.zeros((6, 2)), np.zeros((5, 2)), 4.0, r_old, a_old, balance=False)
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
    layer = make_layer(np.zeros((3, 1)), None, 1.0, r - 1.0, tol=1e-2, balance=False)
    upd = layer.step(r, r)  # primal 0, dual = 3 (r moved by 1 at 3 points)
    assert upd.primal_residual == 0.0 and upd.dual_residual == pytest.approx(3.0)
    assert not upd.converged
    assert layer.step(r, r).converged


def test_residual_balancing_boyd_3_13_and_dual_rescaling():
    assert balanced_rho(2.0, primal_sq=101.0**2, dual_sq=10.0**2) == 4.0  # ||r|| > 10 ||s||
    assert balanced_rho(2.0, primal_sq=1.0, dual_sq=11.0**2) == 1.0       # ||s|| > 10 ||r||
    assert balanced_rho(2.0, primal_sq=5.0, dual_sq=5.0) == 2.0
    r_old = np.zeros((2, 1))
    layer = make_layer(np.zeros((2, 1)), None, 8.0, r_old, tol=1e-12)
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


@pytest.mark.parametrize("kwargs, match", [({"rho": 0.0}, "rho must be positive"), ({"tol": -1.0},
                                                                                    "tol must be positive")])
def test_bad_settings_raise(kwargs, match):
    base = {"rho": 1.0, "tol": 1e-2}
    base.update(kwargs)
    with pytest.raises(ValueError, match=match):
        make_layer(np.zeros((2, 1)), None, base["rho"], np.zeros((2, 1)), tol=base["tol"])


def test_input_reference_requires_u_and_a():
    layer = make_layer(np.zeros((2, 1)), np.zeros((1, 1)), 1.0, np.zeros((2, 1)), np.zeros((1, 1)))
    with pytest.raises(ValueError, match="pass u and a"):
        layer.step(np.zeros((2, 1)), np.zeros((2, 1)))


def test_stall_is_flagged_after_stall_iters_without_progress():
    layer = make_layer(np.zeros((2, 1)), None, 1.0, np.zeros((2, 1)), balance=False, stall_iters=3)
    Cx, r = np.ones((2, 1)), np.zeros((2, 1))  # a residual that never shrinks
    flags = [layer.step(Cx, r).stalled for _ in range(5)]
    assert flags == [False, False, False, True, True]
    layer = make_layer(np.zeros((2, 1)), None, 1.0, np.zeros((2, 1)), balance=False, stall_iters=3)
    flags = [layer.step(Cx * 0.5**k, r).stalled for k in range(6)]  # halving: progress every step
    assert not any(flags)


def test_over_relaxed_dual_update_matches_its_closed_form_by_hand():
    """alpha = 1.6: v^{k+1} = v^k + C x^{k+1} - (1.6 r^{k+1} - 0.6 C x^k), the same for w with
    (a, u), from the second iteration on (the first relaxes nothing toward the initial guess);
    residuals are measured on the unrelaxed r (tol means the same)."""
    Cx0 = np.array([[1.0], [2.0]])  # r^0 = C x^0
    u0 = np.array([[0.5]])
    layer = make_layer(np.zeros((2, 1)), np.zeros((1, 1)), 1.0, Cx0, u0, balance=False, relax=1.6)
    r1, Cx1 = np.array([[1.0], [3.0]]), np.array([[1.0], [2.5]])
    a1, u1 = np.array([[1.5]]), np.array([[1.0]])
    upd = layer.step(Cx1, r1, u1, a1)
    np.testing.assert_array_equal(upd.v, Cx1 - r1)  # iteration 1: not relaxed
    np.testing.assert_array_equal(upd.w, u1 - a1)
    assert upd.primal_residual == pytest.approx(0.5**2 + 0.5**2)  # ||C x1 - r1||^2 + ||u1 - a1||^2
    assert upd.dual_residual == pytest.approx(1.0**2 + 1.0**2)    # ||r1 - r0||^2 + ||a1 - a0||^2
    # iteration 2 relaxes against the C x^1, u^1 it saw: h = 1.6 (2, 4) - 0.6 (1, 2.5) = (2.6, 4.9)
    Cx2, r2, u2, a2 = np.array([[2.0], [4.5]]), np.array([[2.0], [4.0]]), np.array([[2.0]]), np.array([[3.0]])
    upd2 = layer.step(Cx2, r2, u2, a2)
    np.testing.assert_allclose(upd2.v, [[0.0 + 2.0 - 2.6], [-0.5 + 4.5 - 4.9]], atol=1e-12)
    # h_a = 1.6 * 3 - 0.6 * 1 = 4.2; w = -0.5 + 2 - 4.2
    np.testing.assert_allclose(upd2.w, [[-0.5 + 2.0 - 4.2]], atol=1e-12)
    assert upd2.primal_residual == pytest.approx(0.5**2 + 1.0**2)  # unrelaxed r, a
    # alpha = 1 is the unrelaxed update exactly
    plain = make_layer(np.zeros((2, 1)), None, 1.0, Cx0, balance=False, relax=1.0)
    plain.step(Cx1, r1)
    np.testing.assert_array_equal(plain.step(Cx2, r2).v, (Cx1 - r1) + Cx2 - r2)


def test_spectral_rho_by_hand():
    """Xu et al. 2017 on hand-made differences: both curvatures correlated -> sqrt(a b); one
    uncorrelated -> the other; none -> unchanged."""
    from lca_ros.core.dual import spectral_rho

    dh, dlh = (np.array([1.0, 0.0]),), (np.array([2.0, 0.0]),)   # a_SD = a_MG = 2, corr 1
    dg, dl = (np.array([0.0, 1.0]),), (np.array([0.0, 8.0]),)   # b_SD = b_MG = 8, corr 1
    assert spectral_rho(5.0, dh, dlh, dg, dl) == pytest.approx(4.0)
    ortho = (np.array([1.0, 0.0]),)  # <dg, dl> = 0: uncorrelated
    assert spectral_rho(5.0, dh, dlh, (np.array([0.0, 1.0]),), ortho) == pytest.approx(2.0)
    assert spectral_rho(5.0, (np.array([0.0, 1.0]),), ortho, dg, dl) == pytest.approx(8.0)
    assert spectral_rho(5.0, (np.array([0.0, 1.0]),), ortho, (np.array([0.0, 1.0]),), ortho) == 5.0
    # a_MG = 1, a_SD = 5 (2 a_MG <= a_SD): a = a_SD - a_MG / 2 = 4.5
    dh2, dlh2 = (np.array([1.0, 0.0]),), (np.array([1.0, 2.0]),)
    assert spectral_rho(5.0, dh2, dlh2, (np.array([0.0, 1.0]),), ortho) == pytest.approx(4.5)


def test_spectral_layer_updates_every_t_f_iterations_and_rescales_the_duals():
    layer = make_layer(np.zeros((2, 1)), None, 8.0, np.zeros((2, 1)), tol=1e-12, rho_rule="spectral",
                      spectral_every=2)
    rhos = []
    for k in range(1, 5):
        upd = layer.step(np.full((2, 1), 1.0 / k), np.full((2, 1), 0.5 / k))
        rhos.append(upd.rho)
    assert rhos[0] == 8.0 and rhos[2] == rhos[1]  # odd iterations keep rho
    assert layer.rho_bounds[0] <= rhos[-1] <= layer.rho_bounds[1]


def test_a_layer_given_its_c_x0_later_steps_as_one_built_with_it():
    """The dual node builds the layer before the tracker's x^0 is in (Trajectory(s, 0)) and gives it
    C x^0 by DualLayer.begin: the same steps, bit for bit; no step before begin."""
    rng = np.random.default_rng(0)
    v0, w0, r0, a0 = rng.normal(size=(4, 2)), rng.normal(size=(3, 2)), rng.normal(size=(4, 2)), rng.normal(size=(3, 2))
    kw = dict(tol=1e-12, rho_rule="spectral", spectral_every=2, relax=1.6)
    now, later = make_layer(v0, w0, 0.7, r0, a0, **kw), make_layer(v0, w0, 0.7, None, None, **kw)
    assert later.awaiting and np.array_equal(later.v, now.v) and later.rho == now.rho
    with pytest.raises(ValueError, match="begin"):
        later.step(r0, r0, a0, a0)
    later.begin(r0, a0)
    for _ in range(5):
        args = rng.normal(size=(4, 2)), rng.normal(size=(4, 2)), rng.normal(size=(3, 2)), rng.normal(size=(3, 2))
        a, b = now.step(*args), later.step(*args)
        assert np.array_equal(a.v, b.v) and np.array_equal(a.w, b.w) and a.rho == b.rho
        assert (a.primal_residual, a.dual_residual) == (b.primal_residual, b.dual_residual)
    with pytest.raises(ValueError, match="stepped"):
        later.begin(r0, a0)


def test_bad_rho_rule_raises():
    with pytest.raises(ValueError, match="rho_rule"):
        make_layer(np.zeros((2, 1)), None, 1.0, np.zeros((2, 1)), rho_rule="magic")


# ---- the iteration's other pure steps (issue 30, item 3) ------------------------------------
def test_the_stop_rules_in_their_order():
    from lca_ros.core.dual import continues, finished, past_deadline

    assert continues(1, 5, False, False, False) and not finished(1, 5, False, False, False)
    assert not continues(5, 5, False, False, False) and finished(5, 5, False, False, False)  # max_iters
    assert not continues(2, 5, True, False, False) and not finished(2, 5, False, False, False)  # converged
    for flags in ((True, False, False), (False, True, False), (False, False, True)):  # stalled, non-finite, late
        assert finished(2, 5, *flags) and not continues(2, 5, False, *flags)
    assert not past_deadline(10.0, 9.0, None)  # no deadline
    assert not past_deadline(10.0, 9.0, 11.5) and past_deadline(10.0, 9.0, 10.5)  # one more 1 s iteration


def test_the_stop_rules_and_the_oracle_count_trace_under_jax():
    import jax
    import jax.numpy as jnp

    from lca_ros.core.dual import continues, oracle_count

    f = jax.jit(lambda k, c, s, b: continues(k, 5, c, s, b, xp=jnp))
    cases = [(1, False, False, False), (5, False, False, False), (2, True, False, False), (2, False, True, False)]
    for k, c, s, b in cases:
        assert bool(f(k, c, s, b)) == bool(continues(k, 5, c, s, b))
    assert int(jax.jit(oracle_count)(jnp.int32(7), jnp.int32(3))) == oracle_count(7, 3) == 11


@pytest.mark.parametrize("with_a", [False, True])
def test_tracker_costs_are_eq_6b_and_the_same_on_numpy_and_jax(with_a):
    import jax.numpy as jnp

    import lca_ros._jax  # noqa: F401  (float64 before any tracing)
    from lca_ros.core.dual import planner_input, tracker_costs

    rng = np.random.default_rng(1)
    N, q, m, rho = 4, 2, 3, 2.5
    h, v = rng.standard_normal((N + 1, q)), rng.standard_normal((N + 1, q))
    A = rng.standard_normal((m, m))
    R, u_ref = A @ A.T + np.eye(m), rng.standard_normal(m)
    h_a, w = (rng.standard_normal((N, m)), rng.standard_normal((N, m))) if with_a else (None, None)
    W, y, S, c = tracker_costs(rho, h, v, R, u_ref, N, h_a, w)
    np.testing.assert_array_equal(W, np.broadcast_to(rho / 2 * np.eye(q), (N + 1, q, q)))
    np.testing.assert_array_equal(y, h - v)
    np.testing.assert_array_equal(S, R + (rho / 2 * np.eye(m) if with_a else 0.0))
    want = R @ u_ref + (rho / 2 * (h_a - w) if with_a else 0.0)  # S c_t = R u_ref (+ rho/2 (h_a - w)): eq. (6b)
    np.testing.assert_allclose(c @ S.T, np.broadcast_to(want, (N, m)), atol=1e-12)
    j = tracker_costs(rho, jnp.asarray(h), jnp.asarray(v), jnp.asarray(R), jnp.asarray(u_ref), N,
                      None if h_a is None else jnp.asarray(h_a), None if w is None else jnp.asarray(w), xp=jnp)
    for a, b in zip((W, y, S, c), j):
        np.testing.assert_allclose(np.asarray(b), a, rtol=1e-13, atol=1e-15)
    y_r, y_a = planner_input(h, v, h_a, w)
    np.testing.assert_array_equal(y_r, h + v)
    assert (y_a is None) == (not with_a) and (y_a is None or np.array_equal(y_a, h_a + w))
