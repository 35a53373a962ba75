"""What a resolved problem is, and the checks every way of naming one shares.

A :class:`Spec` is a problem with its ADMM options; ``overrides`` (the ``--set KEY=VALUE``
pairs) split into ADMM options, build keys (``horizon``, ``x0``, ``cost_form``, ``goal``) and
system parameters. :class:`InputError` is bad input from the user: the CLI's exit 2.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..core.admm import ADMMOptions
from ..core.problem import Problem

METHODS = ("admm", "ilqr")
OPTION_KEYS = ("tol", "rho", "max_iters", "tracker_iters", "tracker_tol", "balance_rho", "mu", "tau", "rho_max", "stall_iters", "fused",
               "relax", "rho_rule", "spectral_every", "spectral_cor", "spectral_step", "variant")
BUILD_KEYS = ("horizon", "x0", "cost_form", "goal")


class InputError(ValueError):
    """Bad input from the user (unknown scenario or key, bad shapes, malformed file): exit 2."""


@dataclass(frozen=True)
class Spec:
    """A resolved problem: the problem, its ADMM options, the baseline's iteration limit."""

    name: str
    problem: Problem
    options: ADMMOptions
    baseline_iters: int = 200


def split_overrides(overrides: dict) -> tuple[dict, dict, dict]:
    opts = {k: v for k, v in overrides.items() if k in OPTION_KEYS}
    build = {k: v for k, v in overrides.items() if k in BUILD_KEYS}
    params = {k: v for k, v in overrides.items() if k not in OPTION_KEYS and k not in BUILD_KEYS}
    return opts, build, params


def _show(v) -> str:
    return f"{v:g}" if isinstance(v, float) else repr(v) if not isinstance(v, int) or isinstance(v, bool) else str(v)


def check_build(build: dict, n: int | None = None) -> dict:
    """``build`` (the ``horizon``/``x0``/``goal`` overrides) checked: the horizon an integer >= 1,
    ``x0``/``goal`` finite numbers (``x0`` of ``n`` entries when given); InputError naming the key."""
    out = dict(build)
    if out.get("horizon") is not None:
        h = out["horizon"]
        ok = isinstance(h, (int, float, np.integer, np.floating)) and not isinstance(h, bool)
        if not (ok and np.isfinite(h) and float(h) == int(h) and int(h) >= 1):
            raise InputError(f"horizon must be an integer >= 1, got {_show(h)}")
        out["horizon"] = int(h)
    for key in ("x0", "goal"):
        if out.get(key) is None:
            continue
        v = out[key]
        try:
            if isinstance(v, (str, bytes, dict, bool)):
                raise ValueError
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{key} must be a list of numbers, got {v!r}") from None
        if not np.all(np.isfinite(a)):
            raise InputError(f"{key} must be finite numbers, got {a.tolist()}")
        if key == "x0" and n is not None and a.shape != (n,):
            raise InputError(f"x0 has shape {a.shape}, expected ({n},): the state is {n}-D")
        out[key] = a
    return out


def merge_options(base: ADMMOptions, opts: dict) -> ADMMOptions:
    try:
        return dataclasses.replace(base, **opts)
    except (TypeError, ValueError) as e:
        raise InputError(str(e)) from None


