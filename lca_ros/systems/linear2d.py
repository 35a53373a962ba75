"""The paper's 2-D linear system, eq. (19): ``x_{t+1} = A x_t + B u_t + H w_t``.

``A = [[1, 1], [0, 1]]``, ``B = I``, ``H = 0.1 I`` in the noisy variant. It is already
discrete, so :func:`step` is exact and needs no integrator.
"""

from __future__ import annotations

import numpy as np

__all__ = ["A", "B", "H", "reference_signal", "step"]

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.eye(2)
H = 0.1 * np.eye(2)
N_STATE, N_INPUT = 2, 2


def step(x, u, t=0):
    """``A x + B u`` (eq. 19 without noise)."""
    return A @ x + B @ u


def reference_signal(horizon: int, omega: float = 0.5, radius: float = 2.0) -> np.ndarray:
    """The circle ``s_t = (2 cos(omega t), 2 sin(omega t))``, ``t = 0..N``: ``[N+1, 2]``."""
    t = np.arange(horizon + 1)
    return radius * np.stack([np.cos(omega * t), np.sin(omega * t)], axis=1)
