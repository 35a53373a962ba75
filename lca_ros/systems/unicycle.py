"""Unicycle (car-like robot): ``x = (x1, x2, theta)``, ``u = (v, omega)``::

    x1d = v cos(theta),  x2d = v sin(theta),  thetad = omega
"""

from __future__ import annotations

__all__ = ["PARAMS", "ode"]

PARAMS: dict = {}
N_STATE, N_INPUT = 3, 2


def ode(x, u, params=PARAMS):
    from .._jax import jnp  # noqa: PLC0415  (JAX on first evaluation: a problem builds without it)
    return jnp.array([u[0] * jnp.cos(x[2]), u[0] * jnp.sin(x[2]), u[1]])
