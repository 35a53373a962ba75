"""The quadratic cost every tracker minimises, and what a tracker returns.

The (x, u)-update, paper eq. (6b), with the low-order map ``r = C x`` (eq. 21) and the
redundant input ``a = u`` (eq. 22), is::

    min_{x,u}  rho/2 sum_{t=0..N} ||C x_t - r_t + v_t||^2
             + sum_{t<N} (u_t - u_ref)^T R (u_t - u_ref) [+ rho/2 ||u_t - a_t + w_t||^2]
    s.t.       x_{t+1} = f(x_t, u_t, t),  x_0 = xi

Up to a constant that is the tracking form (:class:`TrackingCost`)::

    sum_{t=0..N} (C x_t - y_t)^T W_t (C x_t - y_t) + sum_{t<N} (u_t - c_t)^T S (u_t - c_t)
                 [+ sum_{t=0..N} (x_t - z)^T P_t (x_t - z)]

the last term the problem's cost on its free states (``P = Qx``, ``z = x_ref``; absent without one).

with ``W_t = rho/2 I``, ``y = r - v``, ``S = R [+ rho/2 I]``, ``c_t = S^{-1}(R u_ref [+ rho/2 (a_t - w_t)])``.
The standalone iLQR baseline minimises the original objective (eq. 1), the same form with
``W = Q``, ``y = g``, ``S = R``, ``c = u_ref``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Union

import numpy as np

from ..dual import tracker_costs
from ..problem import Problem

__all__ = ["admm_tracking_cost", "ILQRGains", "LinearGains", "objective_cost", "TrackingCost", "TrackResult"]


@dataclass(frozen=True)
class TrackingCost:
    """``W: [N+1, q, q]``, ``y: [N+1, q]``, ``S: [m, m]``, ``c: [N, m]``, and ``P: [N+1, n, n]``,
    ``z: [n]`` or None (see module docstring)."""

    W: np.ndarray
    y: np.ndarray
    S: np.ndarray
    c: np.ndarray
    P: np.ndarray | None = None
    z: np.ndarray | None = None

    def value(self, x: np.ndarray, u: np.ndarray, C: np.ndarray) -> float:
        e = np.asarray(x) @ np.asarray(C).T - self.y
        d = np.asarray(u) - self.c
        out = np.einsum("ti,tij,tj->", e, self.W, e) + np.einsum("ti,ij,tj->", d, self.S, d)
        if self.P is not None:
            f = np.asarray(x) - self.z
            out = out + np.einsum("ti,tij,tj->", f, self.P, f)
        return float(out)


def admm_tracking_cost(
    problem: Problem,
    r: np.ndarray,
    v: np.ndarray,
    rho: float,
    a: np.ndarray | None = None,
    w: np.ndarray | None = None,
) -> TrackingCost:
    """The (x, u)-update's cost, eq. (6b) (with eqs. 21-22), in tracking form
    (:func:`~lca_ros.core.dual.tracker_costs`, the fused loop's arithmetic too)."""
    f = lambda x: None if x is None else np.asarray(x, dtype=float)  # noqa: E731
    W, y, S, c = tracker_costs(rho, f(r), f(v), f(problem.R), f(problem.u_ref), problem.N, f(a), f(w))
    return TrackingCost(W=np.array(W), y=y, S=np.array(S), c=np.array(c), **_free(problem))


def _free(problem: Problem) -> dict:
    """The free states' cost of the tracking form (none where the problem has none)."""
    if problem.Qx is None:
        return {}
    return {"P": np.asarray(problem.Qx, dtype=float), "z": np.asarray(problem.x_ref, dtype=float)}


def objective_cost(problem: Problem) -> TrackingCost:
    """The original objective ``C_x(C x) + C_u(u)`` (eq. 1) in tracking form (iLQR baseline)."""
    N, m = problem.N, problem.m
    return TrackingCost(
        W=np.asarray(problem.Q, dtype=float),
        y=np.asarray(problem.goal_ref, dtype=float),
        S=np.asarray(problem.R, dtype=float),
        c=np.broadcast_to(np.asarray(problem.u_ref, dtype=float), (N, m)).copy(),
        **_free(problem),
    )


@dataclass(frozen=True)
class LinearGains:
    """The 2DOF law of eq. (14): ``u_t = -K_fb[t] e_t - K_ff[t] mu_t - nu[t]``.

    ``e_t = x_t - r_t``; ``mu_t = (r_t, ..., r_N, 0, ..., 0)`` flattened to ``[(N+1) n]``.
    ``K_fb: [N, m, n]``, ``K_ff: [N, m, (N+1) n]``, ``nu: [N, m]``.
    """

    K_fb: np.ndarray
    K_ff: np.ndarray
    nu: np.ndarray


@dataclass(frozen=True)
class ILQRGains:
    """The local feedback law of iLQR: ``u_t = u*_t + K[t] (x_t - x*_t)``, ``K: [N, m, n]``."""

    K: np.ndarray


@dataclass(frozen=True)
class TrackResult:
    """A tracker's answer: ``x: [N+1, n]``, ``u: [N, m]``, its gains, and ``iterations``
    (1 for the exact linear solve; the iLQR iterations otherwise — the paper's oracle count)."""

    x: np.ndarray
    u: np.ndarray
    gains: Union[LinearGains, ILQRGains]
    iterations: int
