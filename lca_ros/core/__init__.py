"""The math of lca_ros: the OCP, the three ADMM layers and the loop that composes them.
It imports numpy, JAX, SciPy and cvxpy, and the integrators of lca_ros.systems (the plant runs a
problem's ODE with them): no middleware, nothing else of lca_ros.

Layers (paper eq. 6):

- :mod:`.planner`  trajectory generation, the r-update (6a);
- :mod:`.tracker`  feedback control, the (x, u)-update (6b): ``lqr`` (linear), ``ilqr`` (nonlinear);
- :mod:`.dual`     the multiplier update (6c), residuals and residual-balancing rho;
- :mod:`.admm`     the loop that composes them and records the history.
"""

from .. import _jax  # noqa: F401  (float64 + persistent compile cache, before any tracing)
