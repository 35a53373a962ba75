"""Explicit one-step integrators: ``x_{t+1} = step(ode, x_t, u_t, dt)`` (zero-order hold on u)."""

from __future__ import annotations

from typing import Callable

__all__ = ["discretize", "euler_step", "rk4_step"]


def euler_step(ode: Callable, x, u, dt: float):
    """Forward Euler: ``x + dt * ode(x, u)`` (the paper's discretisation)."""
    return x + dt * ode(x, u)


def rk4_step(ode: Callable, x, u, dt: float):
    """Classical 4th-order Runge-Kutta with ``u`` held over the step."""
    k1 = ode(x, u)
    k2 = ode(x + 0.5 * dt * k1, u)
    k3 = ode(x + 0.5 * dt * k2, u)
    k4 = ode(x + dt * k3, u)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def discretize(ode: Callable, dt: float, method: str = "euler", substeps: int = 1) -> Callable:
    """The one-step map ``f(x, u, t)`` of ``ode`` over ``dt`` with ``substeps`` equal sub-steps.

    ``method`` is ``"euler"`` or ``"rk4"``.
    """
    steps = {"euler": euler_step, "rk4": rk4_step}
    if method not in steps:
        raise ValueError(f"unknown integrator {method!r}; expected one of {sorted(steps)}")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    step, h = steps[method], dt / substeps

    def f(x, u, t=0):
        from .._jax import jnp  # noqa: PLC0415  (JAX on first evaluation: a problem builds without it)
        x = jnp.asarray(x)
        for _ in range(substeps):
            x = step(ode, x, u, h)
        return x

    return f
