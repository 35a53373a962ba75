"""What a solve starts from and what it returns: the warm starts (primal, dual) and :class:`SolveResult`.
It imports NumPy only (the initial guess's rollout is :func:`lca_ros.core.rollout.initial_guess`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .problem import Problem
from .tracker.cost import ILQRGains

__all__ = ["DualStart", "from_ilqr", "initial_inputs", "shift_plan", "SolveResult", "stop_reason"]


@dataclass(frozen=True)
class SolveResult:
    """What a solve returns (ADMM or the iLQR baseline), with the history a plot needs.

    ``x: [N+1, n]``, ``u: [N, m]``, ``r: [N+1, q]`` (for iLQR, ``C x``), ``a: [N, m]`` or None;
    ``gains`` the final tracker's gains; ``iterations`` the solver's own (ADMM iterations, or
    iLQR iterations for the baseline); ``history["stop_reason"]`` why the solver stopped, in its
    own words (ADMM: :func:`stop_reason`; iLQR: its ``status``, e.g. ``no_decrease``); for ADMM
    ``history`` also maps ``primal_residual``, ``dual_residual``, ``rho``,
    ``tracker_iterations`` to per-iteration lists. Quantities a method does not have are None
    (the iLQR baseline has no ``primal_residual``, ``dual_residual``, ``rho``, ``v``, ``w``), never 0.
    """

    method: str
    x: np.ndarray
    u: np.ndarray
    r: np.ndarray
    a: np.ndarray | None
    v: np.ndarray | None
    w: np.ndarray | None
    converged: bool
    iterations: int
    oracle_calls: int
    primal_residual: float | None
    dual_residual: float | None
    rho: float | None
    gains: object
    wall_time_s: float
    history: dict = field(default_factory=dict)


def from_ilqr(problem: Problem, res, wall_time_s: float) -> SolveResult:
    """The :class:`SolveResult` of a standalone iLQR solve (the baseline) from its
    :class:`~.tracker.ilqr.ILQRResult`: the one place one is built (``core.admm.solve_ilqr`` and
    ``core.batch.solve_ilqr_batch``). ``history["stop_reason"]`` is iLQR's own ``status``
    (``converged``, ``max_iters``, ``no_decrease``); ``oracle_calls`` its iterations; no ADMM
    quantity (``primal_residual``, ``dual_residual``, ``rho``: None; ``r = C x``, ``a = v = w = None``)."""
    x = np.asarray(res.x)
    return SolveResult(
        method="ilqr", x=x, u=np.asarray(res.u), r=x @ np.asarray(problem.C, dtype=float).T, a=None, v=None, w=None,
        converged=bool(res.converged), iterations=int(res.iterations), oracle_calls=int(res.iterations),
        primal_residual=None, dual_residual=None, rho=None, gains=ILQRGains(K=np.asarray(res.K)),
        wall_time_s=float(wall_time_s), history={"cost": [float(res.cost)], "stop_reason": str(res.status)},
    )


def shift_plan(a, k: int) -> np.ndarray:
    """A trajectory advanced by ``k`` steps: ``a[k:]`` padded with copies of its last row."""
    a = np.asarray(a, dtype=float)
    k = min(max(int(k), 0), a.shape[0])
    return np.concatenate([a[k:], np.repeat(a[-1:], k, axis=0)])


@dataclass(frozen=True)
class DualStart:
    """A warm start of the dual layer: scaled duals ``v: [N+1, q]``, ``w: [N, m]`` or None, rho."""

    v: np.ndarray
    w: np.ndarray | None
    rho: float

    def shifted(self, k: int) -> "DualStart":
        """Advanced by ``k`` steps; the terminal multiplier ``v_N`` (the terminal cost's pull)
        stays at the end, the stage ones move forward."""
        v = np.asarray(self.v, dtype=float)
        v = np.concatenate([shift_plan(v[:-1], k), v[-1:]])
        return DualStart(v, None if self.w is None else shift_plan(self.w, k), self.rho)

    def with_rho(self, rho: float) -> "DualStart":
        """The same unscaled duals ``y = rho v`` (and ``rho w``) at penalty ``rho``: ``v`` and ``w``
        scaled by ``rho_old / rho``."""
        f = float(self.rho) / float(rho)
        return DualStart(np.asarray(self.v, dtype=float) * f, None if self.w is None else np.asarray(self.w) * f,
                         float(rho))


def initial_inputs(problem: Problem, u_init=None) -> np.ndarray:
    """``u^0``: the warm start ``u_init`` (checked), default ``u_ref`` at every step; ``x^0`` is its
    rollout (:func:`lca_ros.core.rollout.initial_guess`)."""
    N, m = problem.N, problem.m
    u0 = np.tile(np.asarray(problem.u_ref, dtype=float), (N, 1)) if u_init is None else np.asarray(u_init, dtype=float)
    if u0.shape != (N, m):
        raise ValueError(f"u_init has shape {u0.shape}, expected {(N, m)}")
    return u0


def stop_reason(converged: bool, stalled: bool, non_finite: bool, deadline: bool = False) -> str:
    """Why a solve ended (the termination rules of :mod:`.admm`, in their order; ``deadline``: a
    request's time budget ran out, the graph's dual node only)."""
    return ("converged" if converged else "non_finite" if non_finite else "stalled" if stalled else
            "deadline" if deadline else "max_iters")
