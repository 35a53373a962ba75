"""ADMM's settings (:class:`ADMMOptions`), checked when made, and the presets that name a variant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dual import RHO_RULES
from .problem import Problem


VARIANTS = {
    "ours": {},
    # the paper's algorithm: rho0 = 25, no relaxation, residual balancing, 10 iLQR iterations
    # per (6b); the stall rule (not the paper's) keeps its former window of 150 iterations
    "paper": {"relax": 1.0, "rho_rule": "balance", "tracker_iters": 10, "rho": 25.0, "stall_iters": 150},
}


def _show(v) -> str:
    """``v`` as a message shows it: numbers plainly (``nan``, ``2.5``), anything else repr'd."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
        return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)
    return repr(v)


def _is_positive_number(v) -> bool:
    """A real number (not a bool), finite and > 0."""
    return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
            and bool(np.isfinite(v)) and v > 0)


def _is_count(v, least: int) -> bool:
    """An integer (``3`` or ``3.0``, not ``2.5`` or a bool) >= ``least``."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        return False
    return bool(np.isfinite(v)) and float(v) == int(v) and int(v) >= least


@dataclass(frozen=True)
class ADMMOptions:
    """ADMM settings; the defaults were chosen by measurement over the paper's table rows (README).

    ``rho`` is rho0 (the paper's 25; 0.5 here). ``tracker_iters`` caps the warm-started iLQR
    iterations per (x, u)-update: the paper uses 10; 2 reach the same success with fewer oracle
    calls. ``relax`` is the over-relaxation ``alpha`` (1: none, the paper's; 1.6 here),
    ``rho_rule`` the penalty rule: ``"balance"`` (residual balancing, mu = 10, tau = 2, the
    paper's) or ``"spectral"`` (the default: Xu et al. 2017, every
    ``spectral_every`` iterations, correlation threshold ``spectral_cor``, at most a factor
    ``spectral_step`` per update); see :mod:`.dual`.
    ``balance_rho = False`` keeps rho fixed under either rule.
    ``stall_iters`` is the stall rule's window (constraint sets only; 150 before this rule set).
    ``variant="paper"`` is the paper's algorithm: it sets ``relax = 1``, ``rho_rule = "balance"``,
    ``tracker_iters = 10``, ``rho = 25`` (and ``stall_iters = 150``) whatever else says
    otherwise (``--set variant=paper``); see ``VARIANTS``.
    ``fused`` runs the whole loop as one jit where that is possible.
    """

    rho: float = 0.5
    tol: float = 1e-2
    max_iters: int = 1000
    tracker_iters: int = 2
    tracker_tol: float = 1e-6
    balance_rho: bool = True
    mu: float = 10.0
    tau: float = 2.0
    rho_max: float = 1e4
    stall_iters: int = 50
    fused: bool = True
    relax: float = 1.6
    rho_rule: str = "spectral"
    spectral_every: int = 10
    spectral_cor: float = 0.2
    spectral_step: float = 2.0
    variant: str = "ours"

    def __post_init__(self):
        if self.variant not in VARIANTS:
            raise ValueError(f"variant must be one of {list(VARIANTS)}, got {self.variant!r}")
        for key, value in VARIANTS[self.variant].items():
            object.__setattr__(self, key, value)
        if not 0.0 < float(self.relax) < 2.0:
            raise ValueError(f"relax must be in (0, 2), got {self.relax}")
        if self.rho_rule not in RHO_RULES:
            raise ValueError(f"rho_rule must be one of {list(RHO_RULES)}, got {self.rho_rule!r}")
        if not float(self.spectral_step) > 1.0:
            raise ValueError(f"spectral_step must be > 1, got {self.spectral_step}")
        if int(self.spectral_every) < 1:
            raise ValueError(f"spectral_every must be >= 1, got {self.spectral_every}")
        for key in ("rho", "tol"):
            if not _is_positive_number(getattr(self, key)):
                raise ValueError(f"{key} must be positive and finite, got {_show(getattr(self, key))}")
        for key in ("max_iters", "tracker_iters"):
            if not _is_count(getattr(self, key), 1):
                raise ValueError(f"{key} must be an integer >= 1, got {_show(getattr(self, key))}")
            object.__setattr__(self, key, int(getattr(self, key)))


def stall_iters(problem: Problem, options: ADMMOptions) -> int | None:
    """The stall rule applies where constraint sets can make ``x = r`` unreachable."""
    return None if problem.planner_is_closed_form or not options.stall_iters else int(options.stall_iters)
