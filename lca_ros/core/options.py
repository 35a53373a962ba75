"""ADMM's settings (:class:`ADMMOptions`), each declared once (:mod:`.settings`), and the
presets that name a variant."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from .problem import Problem
from .settings import check_value, setting, settings_of

__all__ = ["ADMMOptions", "RHO_RULES", "VARIANTS", "stall_iters"]

RHO_RULES = ("balance", "spectral")

VARIANTS = {
    "ours": {},
    # the paper's algorithm: rho0 = 25, no relaxation, residual balancing, 10 iLQR iterations
    # per (6b); the stall rule (not the paper's) keeps its former window of 150 iterations
    "paper": {"relax": 1.0, "rho_rule": "balance", "tracker_iters": 10, "rho": 25.0, "stall_iters": 150},
}


@dataclass(frozen=True)
class ADMMOptions:
    """ADMM settings; the defaults were chosen by measurement over the paper's table rows
    (docs/method.md). ``owner`` names the node that serves a setting as a ROS parameter; the
    others are fixed for a graph. ``variant="paper"`` is the paper's algorithm: it sets the
    values of ``VARIANTS["paper"]`` whatever else says otherwise (``--set variant=paper``).
    The rho rules are defined in :mod:`.dual`."""

    rho: float = setting(0.5, "initial ADMM penalty rho^0 of each solve (the paper's 25)", "(0, inf)", owner="dual")
    tol: float = setting(1e-2, "convergence threshold on both squared residuals", "(0, inf)", owner="dual")
    max_iters: int = setting(1000, "ADMM iteration limit per solve", "[1, inf)", owner="dual")
    tracker_iters: int = setting(2, "warm-started iLQR iterations per (x, u)-update, eq. (6b) (the paper's 10)",
                                 "[1, inf)", owner="tracker")
    tracker_tol: float = setting(1e-6, "iLQR stopping tolerance on the relative cost decrease", "[0, 1e6]",
                                 owner="tracker")
    balance_rho: bool = setting(True, "adapt rho by rho_rule (false: rho stays rho^0)", owner="dual")
    mu: float = setting(10.0, "residual balancing: rescale rho when one residual exceeds mu times the other",
                        "[1, 1e6]", owner="dual")
    tau: float = setting(2.0, "residual balancing: the factor rho is multiplied or divided by", "[1, 1e3]",
                         owner="dual")
    rho_max: float = setting(1e4, "upper bound of rho under either rule", "(0, inf)", owner="dual")
    stall_iters: int = setting(50, "iterations without progress of the primal residual that end a constrained "
                               "solve as stalled (0: never)", "[0, inf)", owner="dual")
    fused: bool = setting(True, "run the whole loop as one jit where the planner has a closed form (in process)")
    relax: float = setting(1.6, "over-relaxation alpha, Boyd et al. sec. 3.4.3 (1: none, the paper's)", "(0, 2)")
    rho_rule: str = setting("spectral", "penalty rule: 'spectral' (Xu et al. 2017, balancing as its fallback) or "
                            "'balance' (residual balancing, Boyd et al. eq. 3.13)", choices=RHO_RULES, owner="dual")
    spectral_every: int = setting(10, "spectral rule: iterations between rho updates", "[1, inf)")
    spectral_cor: float = setting(0.2, "spectral rule: correlation a curvature estimate needs to be used", "[0, 1]")
    spectral_step: float = setting(2.0, "spectral rule: largest factor of one rho update", "(1, inf)")
    variant: str = setting("ours", "'ours' (these defaults) or 'paper' (the paper's algorithm)",
                           choices=tuple(VARIANTS))

    def __post_init__(self):
        declared = settings_of(self)
        variant = check_value(declared["variant"], self.variant)
        for key, value in VARIANTS[variant].items():
            object.__setattr__(self, key, value)
        for name, s in declared.items():
            object.__setattr__(self, name, check_value(s, getattr(self, name)))

    def replace(self, **changes) -> "ADMMOptions":
        return dataclasses.replace(self, **changes)


def stall_iters(problem: Problem, options: ADMMOptions) -> int | None:
    """The stall rule applies where constraint sets can make ``x = r`` unreachable."""
    return None if problem.planner_is_closed_form or not options.stall_iters else int(options.stall_iters)
