"""Where the simulation data lives: the top-level ``sim/`` of a clone, or its copy in a wheel.

An editable install reads ``sim/`` from the clone (edit a file there and the next run sees
it); a built wheel carries the same files as package data, ``lca_ros/_sim/``
(``msgs_schema/build_backend.py`` puts them there).
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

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
    import yaml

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
    """The plant's default settings, ``sim/plant.yaml``."""
    return dict(read_yaml(sim_dir() / "plant.yaml"))


@lru_cache(maxsize=None)
def experiments() -> dict:
    """The paper's studies, ``sim/experiments.yaml``."""
    return dict(read_yaml(sim_dir() / "experiments.yaml"))
