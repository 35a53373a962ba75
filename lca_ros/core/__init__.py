"""The math of lca_ros: the OCP, the three ADMM layers and the loop that composes them.
It imports numpy, JAX, SciPy and cvxpy, and the integrators of lca_ros.systems (the plant runs a
problem's ODE with them): no middleware, nothing else of lca_ros.

This package imports nothing itself: each module that uses JAX imports :mod:`lca_ros._jax` first
(float64 and the compile cache, before any tracing), so that the declarations (:mod:`.settings`,
:mod:`.options`, :mod:`.plant_settings`, :mod:`.robot_settings`) and :mod:`.problem` load without
JAX, for the command line's checks before anything heavy (``lca-ros solve nope``).

Layers (paper eq. 6):

- :mod:`.planner`  trajectory generation, the r-update (6a);
- :mod:`.tracker`  feedback control, the (x, u)-update (6b): ``lqr`` (linear), ``ilqr`` (nonlinear);
- :mod:`.dual`     the multiplier update (6c), residuals and residual-balancing rho;
- :mod:`.admm`     the loop that composes them and records the history.
"""
