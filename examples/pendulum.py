"""A user's own system in Python: a torque-limited pendulum swing-up.

Run:  lca-ros solve examples.pendulum:make_problem      (from the repository root)
"""

import jax.numpy as jnp
import numpy as np

from lca_ros.core.admm import ADMMOptions
from lca_ros.core.problem import Problem
from lca_ros.systems import discretize

PARAMS = {"g": 9.81, "l": 1.0, "b": 0.1, "u_max": 3.0}


def ode(x, u, p=PARAMS):
    """theta'' = -g/l sin(theta) - b theta' + u_max tanh(u)."""
    return jnp.stack([x[1], -p["g"] / p["l"] * jnp.sin(x[0]) - p["b"] * x[1] + p["u_max"] * jnp.tanh(u[0])])


DYNAMICS = discretize(ode, 0.1, "rk4")


def make_problem():
    N = 40
    goal = np.array([np.pi, 0.0])
    Q = np.concatenate([np.tile(0.1 * np.eye(2), (N, 1, 1)), 1000.0 * np.eye(2)[None]])
    problem = Problem(
        name="pendulum", dynamics=DYNAMICS, x0=np.zeros(2), horizon=N, m=1, C=np.eye(2), Q=Q,
        goal_ref=np.tile(goal, (N + 1, 1)), R=0.01 * np.eye(1), u_ref=np.zeros(1), goal=goal,
        goal_index=(0, 1), angle_index=(0,), ode=ode, integrator="rk4", params=PARAMS,
    )
    return problem, ADMMOptions(max_iters=2000)
