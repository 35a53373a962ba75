"""Open-loop rollout ``x_{t+1} = f(x_t, u_t, t)`` of a control sequence, jitted once per dynamics, and
the initial guess ``(x^0, u^0)`` of a solve (:func:`initial_guess`)."""

from __future__ import annotations

from functools import lru_cache

import jax
import numpy as np

from .. import _jax  # noqa: F401  (float64 + the compile cache, before any tracing)
from .result import initial_inputs

__all__ = ["initial_guess", "rollout"]


@lru_cache(maxsize=64)
def _rollout_fn(dynamics):
    def run(x0, u):
        def body(x, tu):
            t, ut = tu
            nxt = dynamics(x, ut, t)
            return nxt, nxt

        _, xs = jax.lax.scan(body, x0, (jax.numpy.arange(u.shape[0]), u))
        return jax.numpy.concatenate([x0[None], xs], axis=0)

    return jax.jit(run)


def rollout(dynamics, x0, u) -> np.ndarray:
    """States ``[N+1, n]`` from ``x0: [n]`` under inputs ``u: [N, m]``."""
    return np.asarray(_rollout_fn(dynamics)(np.asarray(x0, dtype=float), np.asarray(u, dtype=float)))


def initial_guess(problem, u_init=None) -> tuple[np.ndarray, np.ndarray]:
    """``(x^0, u^0)``: the warm start (default ``u_ref`` at every step, :func:`~.result.initial_inputs`)
    and its rollout."""
    u0 = initial_inputs(problem, u_init)
    return rollout(problem.dynamics, problem.x0, u0), u0
