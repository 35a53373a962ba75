"""The paper's four systems as JAX vector fields, and the integrators that discretise them.
It imports numpy and JAX only, JAX when a vector field or a step is first evaluated (``from .._jax import jnp``
inside the functions, which configures float64 first): a problem builds without JAX, so the planner and dual
nodes, which never evaluate the dynamics, do not load it.

Each system module exposes ``ode(x, u, params) -> xdot`` (continuous time), its default
parameters ``PARAMS`` and its state/input sizes. :func:`discretize` turns a vector field into
the one-step map ``f(x, u, t)`` the solvers use (Euler at ``dt = 0.1`` as the paper, or RK4);
the plant integrates the same field with RK4 sub-steps and optionally scaled parameters.
"""

from .integrators import discretize, euler_step, rk4_step

__all__ = ["discretize", "euler_step", "rk4_step"]
