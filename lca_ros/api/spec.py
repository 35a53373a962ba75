"""What a resolved problem is, and the checks every way of naming one shares.

A :class:`Spec` is a problem with its ADMM options. The ``--set KEY=VALUE`` pairs split
(:func:`split_overrides`) into ADMM options (:class:`~lca_ros.core.options.ADMMOptions`' fields),
build keys (``horizon``, ``x0``, ``cost_form``, ``goal``, ``mujoco_model``), node settings (the plant's,
:class:`~lca_ros.core.plant_settings.PlantSettings`, and the graph's, :class:`GraphSettings`) and the rest,
the system's parameters. :class:`InputError` is bad input from the user: the CLI's exit 2.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import secrets
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..core.options import ADMMOptions
from ..core.plant_settings import PlantSettings
from ..core.problem import Problem
from ..core.robot_settings import RobotSettings
from ..core.settings import Setting, check_value, setting, settings_of, show

__all__ = ["BUILD_KEYS", "GOAL_KEYS", "METHODS", "NODE_KEYS", "OPTION_KEYS", "GraphSettings", "InputError", "Overrides",
           "Spec", "check_build", "merge_options", "new_graph_id", "server_settings", "settings_differences",
           "settings_hash", "split_overrides"]

METHODS = ("admm", "ilqr")


@dataclass(frozen=True)
class GraphSettings:
    """What the nodes of one graph share and how long its launcher waits for them."""

    graph_id: int = setting(0, "the graph the node belongs to: the plant stamps its requests with it, the solver "
                            "nodes serve them first (0: none; lca-ros launch draws one)", "[0, 9223372036854775807]",
                            owner="all", read_only=True)
    node_timeout: float = setting(30.0, "seconds a node may fall silent (the lease of its DDS liveliness) or the "
                                  "graph make no progress before a watcher names the node", "(0, inf)", owner="all",
                                  read_only=True, unit="seconds")
    authenticate: bool = setting(True, "sign and check the graph's internal messages with a key of this launch "
                                 "(HMAC-SHA256; false: no key, as a node run without LCA_ROS_KEY_FILE)",
                                 owner="launcher")

    def __post_init__(self):
        for name, s in settings_of(self).items():
            object.__setattr__(self, name, check_value(s, getattr(self, name)))


OPTION_KEYS = tuple(settings_of(ADMMOptions))
BUILD_KEYS = ("horizon", "x0", "cost_form", "goal", "mujoco_model")
#: ``--set`` keys that are node settings (the plant's and the graph's), not problem overrides
NODE_KEYS = (*settings_of(PlantSettings), *settings_of(GraphSettings), *settings_of(RobotSettings))
HORIZON = Setting("the horizon N", "[1, inf)", name="horizon", kind=int)


class InputError(ValueError):
    """Bad input from the user (unknown scenario or key, bad shapes, malformed file): exit 2."""


@dataclass(frozen=True)
class Spec:
    """A resolved problem: the problem, its ADMM options, the baseline's iteration limit."""

    name: str
    problem: Problem
    options: ADMMOptions
    baseline_iters: int = 200


class Overrides(NamedTuple):
    """``--set`` pairs by what they set (see the module docstring)."""

    options: dict
    build: dict
    node: dict
    system: dict

    @property
    def problem(self) -> dict:
        """Everything that resolves the problem (options, build keys, system parameters)."""
        return {**self.options, **self.build, **self.system}


def split_overrides(overrides: dict | None) -> Overrides:
    """The ``--set`` pairs as :class:`Overrides`."""
    overrides = dict(overrides or {})
    groups: dict[str, dict] = {"options": {}, "build": {}, "node": {}, "system": {}}
    for k, v in overrides.items():
        group = ("options" if k in OPTION_KEYS else "build" if k in BUILD_KEYS else "node" if k in NODE_KEYS
                 else "system")
        groups[group][k] = v
    return Overrides(**groups)


def new_graph_id() -> int:
    """A random graph id in ``[1, 2**63)`` (a launch's; see ``SolveRequest.graph_id``)."""
    return 1 + secrets.randbelow(2**63 - 1)


def check_build(build: dict, n: int | None = None) -> dict:
    """``build`` (the ``horizon``/``x0``/``goal`` overrides) checked: the horizon an integer >= 1,
    ``x0``/``goal`` finite numbers (``x0`` of ``n`` entries when given); InputError naming the key."""
    out = dict(build)
    if out.get("horizon") is not None:
        try:
            out["horizon"] = check_value(HORIZON, out["horizon"])
        except ValueError as e:
            raise InputError(str(e)) from None
    for key in ("x0", "goal"):
        if out.get(key) is None:
            continue
        v = out[key]
        try:
            if isinstance(v, (str, bytes, dict, bool)):
                raise ValueError
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"{key} must be a list of numbers, got {show(v)}") from None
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


#: ``--set`` keys a client of a serving graph sends with each goal instead of the server's
#: (``x0`` and ``goal`` as the goal's start and goal, ``tol`` and ``max_iters`` as its limits).
GOAL_KEYS = ("x0", "goal", "tol", "max_iters")


def server_settings(target: str, problem_overrides: dict, options: ADMMOptions) -> dict:
    """What a problem solved by a serving graph is made of, but its start: the scenario (or file),
    the ``--set`` problem overrides other than the options and :data:`GOAL_KEYS`, and every ADMM
    option but ``fused`` (a graph runs the layered loop). A client's problem equals the server's
    when these are equal (``--ic`` and ``--seed`` only draw the start)."""
    def plain(v):
        return v.tolist() if isinstance(v, np.ndarray) else v

    overrides = {k: plain(v) for k, v in sorted(problem_overrides.items()) if k not in OPTION_KEYS
                 and k not in GOAL_KEYS}
    return {"scenario": str(target), "overrides": overrides,
            "options": {k: plain(v) for k, v in dataclasses.asdict(options).items() if k != "fused"}}


def settings_hash(settings: dict) -> str:
    """A short digest of :func:`server_settings` (16 hex digits of SHA-256 of its sorted JSON)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]


def settings_differences(mine: dict, server: dict) -> list[str]:
    """The settings in which a client's :func:`server_settings` differ from a server's, other than
    those a goal carries (``tol``, ``max_iters``), as ``"name: mine vs server's"`` lines."""
    out = []
    if mine["scenario"] != server.get("scenario"):
        out.append(f"scenario: {mine['scenario']} vs {server.get('scenario')}")
    for group in ("overrides", "options"):
        a, b = mine.get(group, {}), server.get(group, {})
        for k in sorted(set(a) | set(b)):
            if k not in GOAL_KEYS and a.get(k) != b.get(k):
                out.append(f"{k}: {show(a.get(k))} vs {show(b.get(k))}")
    return out
