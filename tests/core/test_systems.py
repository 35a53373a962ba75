"""Systems and integrators against independent references."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lca_ros.systems import cartpole, discretize, quadrotor, unicycle


def _scipy_flow(ode, x0, u, T):
    sol = solve_ivp(lambda t, x: np.asarray(ode(jnp.asarray(x), jnp.asarray(u))), (0, T), x0, rtol=1e-11, atol=1e-12)
    return sol.y[:, -1]


@pytest.mark.parametrize("ode, x0, u", [
    (cartpole.ode, np.array([0.1, 0.5, -0.2, 0.3]), np.array([0.7])),
    (unicycle.ode, np.array([0.0, 1.0, 0.4]), np.array([1.5, -0.8])),
    (quadrotor.ode, np.r_[np.zeros(6), 0.1, -0.2, 0.3, 0.2, 0.1, -0.3], np.array([5.0, 0.001, -0.002, 0.0005])),
])
def test_rk4_substeps_match_an_adaptive_integrator(ode, x0, u):
    f = discretize(ode, 0.1, "rk4", substeps=10)
    np.testing.assert_allclose(np.asarray(f(x0, u)), _scipy_flow(ode, x0, u, 0.1), atol=1e-7)
    # Euler is first order: its one-step error is O(dt^2), clearly larger
    e = discretize(ode, 0.1, "euler")
    assert np.linalg.norm(np.asarray(e(x0, u)) - _scipy_flow(ode, x0, u, 0.1)) > 1e-6


def test_cartpole_matches_the_textbook_closed_form():
    p = cartpole.PARAMS
    x, u = np.array([0.0, 0.9, 0.3, -1.2]), np.array([0.4])
    mc, mp, l, g = p["m_c"], p["m_p"], p["l"], p["g"]
    th, thd = x[1], x[3]
    F = p["force_limit"] * np.tanh(u[0] / p["input_gain"])
    s, c = np.sin(th), np.cos(th)
    xdd = (F + mp * s * (l * thd**2 + g * c)) / (mc + mp * s**2)
    thdd = (-F * c - mp * l * thd**2 * c * s - (mc + mp) * g * s) / (l * (mc + mp * s**2))
    np.testing.assert_allclose(np.asarray(cartpole.ode(x, u)), [x[2], x[3], xdd, thdd], rtol=1e-12)


def test_quadrotor_hovers_at_the_hover_input():
    x = np.r_[1.0, 2.0, 3.0, np.zeros(9)]
    np.testing.assert_allclose(np.asarray(quadrotor.ode(x, quadrotor.hover_input())), np.zeros(12), atol=1e-12)


def test_unknown_integrator_is_rejected():
    with pytest.raises(ValueError, match="unknown integrator 'midpoint'"):
        discretize(unicycle.ode, 0.1, "midpoint")


def test_time_invariance_of_the_scenarios():
    """What a receding horizon may re-solve: the same stage cost and constraints at every step."""
    from lca_ros import api

    def varies(name):
        return api.resolve(name, 0, 0).problem.time_invariant

    assert varies("unicycle") is None and varies("cartpole") is None and varies("unicycle-obstacle") is None
    assert "stage cost" in varies("linear2d")  # it tracks the circle s_t
    assert "corridor" in varies("unicycle-corridor")  # the corridor turns half way
    p = api.resolve("unicycle", 0, 0).problem
    Q = np.array(p.Q)
    Q[3] *= 2.0
    assert "stage cost" in p.replace(Q=Q).time_invariant
