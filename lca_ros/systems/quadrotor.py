"""Quadrotor, the control-affine 12-state model of Sabatino (2015, ch. 2).

State ``x = (p, pd, eta, omega)``: position ``p = (x, y, z)`` [m], velocity [m/s], Euler angles
``eta = (phi, theta, psi)`` (roll, pitch, yaw; Z-Y-X) [rad], angular velocity [rad/s].
Input ``u = (T, tau_x, tau_y, tau_z)``: collective thrust [N] and body torques [N m].
With the paper's simplification that the Euler-angle rates equal the angular velocity::

    pd_dot  = R(eta) e3 T / m - g e3
    eta_dot = omega
    omega_dot = J^{-1} (tau - omega x J omega)

``R(eta) e3 = (c_phi s_th c_psi + s_phi s_psi, c_phi s_th s_psi - s_phi c_psi, c_phi c_th)``.
Parameters (``PARAMS``): a 450-mm-class quadrotor as used in Luukkonen (2011) and Sabatino
(2015): ``m = 0.468 kg``, ``J = diag(4.856e-3, 4.856e-3, 8.801e-3) kg m^2``, ``g = 9.81``.
The input cost is centred on the hover input ``(m g, 0, 0, 0)`` (:func:`hover_input`).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PARAMS", "hover_input", "ode"]

PARAMS = {"m": 0.468, "Ixx": 4.856e-3, "Iyy": 4.856e-3, "Izz": 8.801e-3, "g": 9.81}
N_STATE, N_INPUT = 12, 4


def hover_input(params=PARAMS) -> np.ndarray:
    return np.array([params["m"] * params["g"], 0.0, 0.0, 0.0])


def ode(x, u, params=PARAMS):
    from .._jax import jnp  # noqa: PLC0415  (JAX on first evaluation: a problem builds without it)
    m, g = params["m"], params["g"]
    J = jnp.array([params["Ixx"], params["Iyy"], params["Izz"]])
    phi, th, psi = x[6], x[7], x[8]
    w = x[9:12]
    cph, sph, cth, sth, cps, sps = jnp.cos(phi), jnp.sin(phi), jnp.cos(th), jnp.sin(th), jnp.cos(psi), jnp.sin(psi)
    thrust_dir = jnp.array([cph * sth * cps + sph * sps, cph * sth * sps - sph * cps, cph * cth])
    acc = thrust_dir * u[0] / m - jnp.array([0.0, 0.0, g])
    wdot = (u[1:4] - jnp.cross(w, J * w)) / J
    return jnp.concatenate([x[3:6], acc, w, wdot])
