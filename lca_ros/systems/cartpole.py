"""Cart-pole, paper eq. (20): ``H(q) qdd + C(q, qd) qd + G(q) = F``, ``q = (p, theta)``.

``x = (p, theta, pd, thetad)``; ``theta = 0`` hangs down, ``theta = pi`` is upright::

    H = [[m_c + m_p, m_p l cos th], [m_p l cos th, m_p l^2]]
    C = [[0, -m_p l thd sin th], [0, 0]]
    G = [0, m_p g l sin th],   F = (force, 0)

The authors' public code uses ``m_c = 10, m_p = 1, l = 0.5, g = 9.81`` and applies the input
through the saturation ``force = 5 tanh(u)``; we write it ``force_limit * tanh(u / input_gain)``
with ``force_limit = 5``, ``input_gain = 1`` by default.
"""

from __future__ import annotations

__all__ = ["PARAMS", "force", "ode"]

PARAMS = {"m_c": 10.0, "m_p": 1.0, "l": 0.5, "g": 9.81, "force_limit": 5.0, "input_gain": 1.0}
N_STATE, N_INPUT = 4, 1


def force(u, params=PARAMS):
    """The applied horizontal force ``force_limit * tanh(u / input_gain)``."""
    from .._jax import jnp  # noqa: PLC0415  (JAX on first evaluation: a problem builds without it)
    return params["force_limit"] * jnp.tanh(u[0] / params["input_gain"])


def ode(x, u, params=PARAMS):
    """``xdot = (qd, H^{-1} (F - C qd - G))``, with the 2x2 inverse written out."""
    from .._jax import jnp  # noqa: PLC0415  (JAX on first evaluation: a problem builds without it)
    mc, mp, l, g = params["m_c"], params["m_p"], params["l"], params["g"]
    th, pd, thd = x[1], x[2], x[3]
    c, s = jnp.cos(th), jnp.sin(th)
    h11, h12, h22 = mc + mp, mp * l * c, mp * l * l        # H
    b1 = force(u, params) + mp * l * thd * s * thd         # F - C qd - G, first row
    b2 = -mp * g * l * s                                   # second row
    det = h11 * h22 - h12 * h12
    qdd = jnp.stack([(h22 * b1 - h12 * b2) / det, (h11 * b2 - h12 * b1) / det])
    return jnp.concatenate([jnp.stack([pd, thd]), qdd])
