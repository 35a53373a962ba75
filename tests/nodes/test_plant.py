"""The plant's true dynamics: RK4 sub-steps of the ODE, model mismatch as scaled parameters."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lca_ros import api
from lca_ros.api.launcher import launch
from lca_ros.core.plant import make_step


def test_mismatch_scales_the_parameters_the_plant_integrates():
    p = api.resolve("cartpole", 0, 0).problem
    x, u = np.array([0.1, 0.5, -0.2, 0.3]), np.array([1.5])
    true = make_step(p, "rk4", 10, {"m_p": 1.2, "l": 0.9})
    params = dict(p.params, m_p=1.2 * p.params["m_p"], l=0.9 * p.params["l"])
    ref = solve_ivp(lambda t, s: np.asarray(p.ode(s, u, params)), (0.0, p.dt), x, rtol=1e-11, atol=1e-12).y[:, -1]
    np.testing.assert_allclose(true(x, u), ref, atol=1e-6)
    assert np.linalg.norm(true(x, u) - make_step(p, "rk4", 10)(x, u)) > 1e-4  # it does change the plant


def test_bad_mismatch_is_refused_before_anything_starts():
    p = api.resolve("cartpole", 0, 0).problem
    with pytest.raises(ValueError, match="bogus"):
        make_step(p, "rk4", 10, {"bogus": 2.0})
    with pytest.raises(ValueError, match="linear"):
        make_step(api.resolve("linear2d", 0, 0).problem, "rk4", 10, {"a": 1.0})
    with pytest.raises(api.InputError, match="bogus"):
        launch("cartpole", overrides={"mismatch": {"bogus": 2.0}}, verbose=False)
