"""Where the simulation data lives: the top-level ``sim/`` of a clone, or its copy in a wheel.

An editable install reads ``sim/`` from the clone (edit a file there and the next run sees
it); a built wheel carries the same files as package data, ``lca_ros/_sim/``
(``msgs_schema/build_backend.py`` puts them there).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache
from pathlib import Path

import yaml

from ..core.plant_settings import PlantSettings

__all__ = ["CLONE", "PACKAGED", "experiments", "plant_defaults", "plant_settings", "read_yaml", "scenario_files",
           "sim_dir"]

PACKAGED = Path(__file__).resolve().parents[1] / "_sim"
CLONE = Path(__file__).resolve().parents[2] / "sim"


def sim_dir() -> Path:
    """The folder holding ``scenarios/``, ``experiments.yaml`` and ``plant.yaml``."""
    for d in (PACKAGED, CLONE):
        if (d / "scenarios").is_dir():
            return d
    raise FileNotFoundError(f"the simulation data is missing: neither {PACKAGED} nor {CLONE} holds scenarios/")


def read_yaml(path: Path):
    """A YAML file's content; ``ValueError`` naming the file where it is not valid YAML."""

    try:
        return yaml.safe_load(Path(path).read_text())
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: malformed YAML: {str(e).splitlines()[0]}") from None


@lru_cache(maxsize=None)
def scenario_files() -> dict[str, Path]:
    """Scenario name -> its file, ``sim/scenarios/NAME.yaml``, in name order."""
    return {p.stem: p for p in sorted((sim_dir() / "scenarios").glob("*.yaml"))}


@lru_cache(maxsize=None)
def plant_defaults() -> dict:
    """The plant's default settings, ``sim/plant.yaml`` (its keys: the fields of
    :class:`~lca_ros.core.plant.PlantSettings`, checked by :func:`plant_settings`)."""
    return dict(read_yaml(sim_dir() / "plant.yaml"))


def plant_settings(overrides: dict | None = None):
    """:class:`~lca_ros.core.plant.PlantSettings` of ``sim/plant.yaml`` with ``overrides``
    (ValueError naming a bad value, or a key the file has that is not a setting)."""
    defaults = plant_defaults()
    fields = {f.name for f in dataclasses.fields(PlantSettings)}
    unknown = sorted((set(defaults) | set(overrides or {})) - fields)
    if unknown:
        raise ValueError(f"unknown plant setting(s) {unknown}; the settings are {sorted(fields)}")
    return PlantSettings(**{**defaults, **dict(overrides or {})})


@lru_cache(maxsize=None)
def experiments() -> dict:
    """The paper's studies, ``sim/experiments.yaml``."""
    return dict(read_yaml(sim_dir() / "experiments.yaml"))
