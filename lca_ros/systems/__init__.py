"""The paper's four systems as JAX vector fields, and the integrators that discretise them.
It imports numpy and JAX only.

Each system module exposes ``ode(x, u, params) -> xdot`` (continuous time), its default
parameters ``PARAMS`` and its state/input sizes. :func:`discretize` turns a vector field into
the one-step map ``f(x, u, t)`` the solvers use (Euler at ``dt = 0.1`` as the paper, or RK4);
the plant integrates the same field with RK4 sub-steps and optionally scaled parameters.
"""

from .. import _jax  # noqa: F401  (float64 before any tracing)
from .integrators import discretize, euler_step, rk4_step

__all__ = ["discretize", "euler_step", "rk4_step"]
