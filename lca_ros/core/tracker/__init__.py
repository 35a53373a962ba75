"""The feedback control layer: the (x, u)-update of ADMM, paper eq. (6b).

``lqr`` solves it exactly for linear systems (eqs. 8-14) and exposes the 2DOF gain split;
``ilqr`` solves it approximately for nonlinear systems (and is the standalone baseline).
Both return a :class:`TrackResult`; both build their cost with :mod:`.cost`.
"""

from .cost import ILQRGains, LinearGains, TrackingCost, TrackResult, admm_tracking_cost, objective_cost

__all__ = [
    "TrackingCost",
    "TrackResult",
    "LinearGains",
    "ILQRGains",
    "admm_tracking_cost",
    "objective_cost",
]
