"""The built-in scenarios: the files of ``sim/scenarios/`` (:mod:`.data`) read in one format (:mod:`.schema`).
It imports core and systems (the problem, the dynamics, the samplers named by the files), nothing else.

A :class:`Scenario` builds a :class:`~lca_ros.core.problem.Problem` from its file and a few
knobs (``x0``, ``horizon``, ``cost_form``, ``goal``, system parameters) and draws its initial
states. ``initial_states(name, count, seed)`` is the one place initial states come from, so
``lca-ros solve --ic k --seed s`` and the k-th row of an experiment use the same state.

Costs (appendix): ``Q_t = 0.1 I`` for ``t < N``, ``Q_N = 1000 I``, ``R = 0.01 I``.
``cost_form="goal"`` (default) penalises the deviation from the goal at every step, as the
iLQR baseline does; ``cost_form="authors"`` is the authors' code: stage references pulled
toward the origin and only the terminal one toward the goal.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.options import ADMMOptions
from ..core.problem import Problem
from . import data as _data
from . import schema
from .data import plant_settings
from .schema import COST_FORMS, dynamics_for

__all__ = ["COST_FORMS", "SCENARIOS", "Scenario", "dynamics_for", "get", "initial_state", "initial_states",
           "plant_settings", "schema"]


@dataclass(frozen=True)
class Scenario:
    """A named problem family, as its file describes it (``data``)."""

    name: str
    summary: str
    data: dict = field(repr=False, default_factory=dict)

    def build(self, x0=None, horizon=None, cost_form=None, goal=None, mujoco_model=None, **params) -> Problem:
        """The problem, with the build overrides over the file's values (:func:`.schema.build`)."""
        return schema.build(self.data, x0=x0, horizon=horizon, cost_form=cost_form, goal=goal,
                            mujoco_model=mujoco_model, **params)

    def sample_x0(self, rng: np.random.Generator) -> np.ndarray:
        return schema.sample_x0(self.data, rng)

    @property
    def options(self) -> ADMMOptions:
        return ADMMOptions(**(self.data.get("options") or {}))

    @property
    def baseline_iters(self) -> int:
        return int(self.data.get("baseline_iters", 200))


def load(path) -> Scenario:
    """The scenario of one file (``ValueError`` naming the file where it is not one)."""
    d = _data.read_yaml(path)
    if not isinstance(d, dict) or "system" not in d:
        raise ValueError(f"{path}: expected a mapping with at least 'system: NAME'")
    unknown = set(d) - schema.KEYS
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {sorted(unknown)}; allowed: {sorted(schema.KEYS)}")
    return Scenario(str(d.get("name", path.stem)), str(d.get("summary", "")), d)


def _listed(scenarios: list[Scenario]) -> dict[str, Scenario]:
    """Listed by system (in :data:`.schema.SYSTEM_NAMES`' order: the paper's), then by name."""
    rank = {name: i for i, name in enumerate(schema.SYSTEM_NAMES)}
    return {s.name: s for s in sorted(scenarios, key=lambda s: (rank.get(s.data.get("system"), len(rank)), s.name))}


SCENARIOS: dict[str, Scenario] = _listed([load(path) for path in _data.scenario_files().values()])
"""Name -> :class:`Scenario`, one per file of ``sim/scenarios/``."""


def get(name: str) -> Scenario:
    """The scenario called ``name``; ``ValueError`` listing the known names otherwise."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}") from None


def initial_states(name: str, count: int, seed: int = 0) -> np.ndarray:
    """The first ``count`` initial states of scenario ``name`` drawn by ``default_rng(seed)``."""
    if count < 1:
        raise ValueError(f"count must be >= 1, got {count}")
    sc = get(name)
    rng = np.random.default_rng(seed)
    return np.stack([np.asarray(sc.sample_x0(rng), dtype=float) for _ in range(count)])


def initial_state(name: str, ic: int = 0, seed: int = 0) -> np.ndarray:
    """The ``ic``-th (0-based) initial state of :func:`initial_states`."""
    if ic < 0:
        raise ValueError(f"--ic must be >= 0, got {ic}")
    return initial_states(name, ic + 1, seed)[ic]
