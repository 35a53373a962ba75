"""Settings declared once: a dataclass field per setting, with its type, range, doc and owner.

A field made by :func:`setting` carries a :class:`Setting` in its metadata::
    rho: float = setting(0.5, "initial ADMM penalty rho^0 of each solve", "(0, inf)", owner="dual")

Everything else is derived from these declarations: the check of a value (:func:`check_value`,
the project's one validator, used by the dataclasses themselves, by ``--set`` and by the nodes'
ROS parameters at start and at run time), the ROS parameter descriptors of the node that owns a
setting (:mod:`lca_ros.nodes.params`), the ``--set`` keys and the README's parameters table.

``interval`` is written as text: ``"[1, 1000000]"``, ``"(0, inf)"``, ``"[0, inf)"``, ``"(0, 2)"``;
a square bracket includes its end, a round one excludes it. ``owner`` is the node that declares
the setting as a ROS parameter (``"dual"``, ``"tracker"``, ``"plant"``, ``"all"`` for every node,
``"launcher"``), or None: a setting fixed for the whole graph (every node's argument).
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

__all__ = ["Interval", "Setting", "check_value", "setting", "settings_of", "show"]

_KINDS = {"bool": bool, "int": int, "float": float, "str": str, "dict": dict}


def show(v) -> str:
    """``v`` as a message shows it: numbers plainly (``nan``, ``2.5``, ``1e+06``), anything else repr'd."""
    if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_)):
        return f"{v:g}" if isinstance(v, (float, np.floating)) else str(v)
    return repr(v)


@dataclass(frozen=True)
class Interval:
    """``lo .. hi`` (``None``: unbounded), each end included unless open."""

    lo: float | None
    hi: float | None
    lo_open: bool = False
    hi_open: bool = False

    @classmethod
    def parse(cls, text: str, kind: type) -> "Interval":
        m = re.fullmatch(r"\s*([\[(])\s*([^,\s]+)\s*,\s*([^\]\s)]+)\s*([\])])\s*", text)
        if not m:
            raise ValueError(f"not an interval: {text!r}")
        num = int if kind is int else float

        def end(s):
            return None if s in ("inf", "-inf") else num(s)

        return cls(end(m[2]), end(m[3]), m[1] == "(", m[4] == ")")

    def __contains__(self, v) -> bool:
        if self.lo is not None and (v < self.lo or (self.lo_open and v == self.lo)):
            return False
        return not (self.hi is not None and (v > self.hi or (self.hi_open and v == self.hi)))

    def __str__(self) -> str:
        lo = "-inf" if self.lo is None else show(self.lo)
        hi = "inf" if self.hi is None else show(self.hi)
        left = "(" if self.lo_open or self.lo is None else "["
        right = ")" if self.hi_open or self.hi is None else "]"
        return f"{left}{lo}, {hi}{right}"


@dataclass(frozen=True)
class Setting:
    """One declared setting (see the module docstring); ``name`` and ``kind`` are filled in by
    :func:`settings_of` from the field."""

    doc: str
    interval: str | None = None
    choices: tuple | None = None
    owner: str | None = None
    read_only: bool = False
    unit: str = ""
    name: str = ""
    kind: type = float
    default: Any = None
    from_file: bool = False  # no default in code: it comes from a data file (``sim/plant.yaml``)

    @property
    def bounds(self) -> Interval | None:
        return None if self.interval is None else Interval.parse(self.interval, self.kind)

    def requirement(self) -> str:
        """What a value must be, as the error message says it (``an integer in [1, 1000000]``)."""
        if self.kind is bool:
            return "true or false"
        if self.kind is str:
            return f"one of {list(self.choices)}" if self.choices else "a string"
        if self.kind is dict:
            return "a mapping of names to numbers, e.g. {m_p: 1.2}"
        b = self.bounds
        if self.kind is int:
            if b is None:
                return "an integer"
            return f"an integer >= {b.lo}" if b.hi is None else f"an integer in [{b.lo}, {b.hi}]"
        if b is None:
            return "a finite number"
        if b.hi is None and b.lo is not None:
            if b.lo_open and b.lo == 0 and not self.unit:
                return "positive and finite"
            unit = f" ({self.unit})" if self.unit else ""
            return f"a finite number {'>' if b.lo_open else '>='} {show(b.lo)}{unit}"
        if b.lo_open or b.hi_open:
            return f"in {b}"
        return f"a number in {b}"


def setting(default, doc: str, interval: str | None = None, *, choices: tuple | None = None, owner: str | None = None,
            read_only: bool = False, unit: str = ""):
    """A dataclass field declaring one setting (``default`` may be ``dataclasses.MISSING``: the
    value then comes from a file, e.g. ``sim/plant.yaml`` for the plant)."""
    meta = {"setting": Setting(doc, interval, tuple(choices) if choices else None, owner, read_only, unit)}
    if isinstance(default, dict):
        return dataclasses.field(default_factory=lambda: dict(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def settings_of(cls) -> dict[str, Setting]:
    """``{name: Setting}`` of every declared field of dataclass ``cls`` (or an instance), in order."""
    out = {}
    for f in dataclasses.fields(cls):
        s = f.metadata.get("setting")
        if s is None:
            continue
        kind = f.type if isinstance(f.type, type) else _KINDS[str(f.type).split("|")[0].strip()]
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        missing = default is dataclasses.MISSING
        out[f.name] = dataclasses.replace(s, name=f.name, kind=kind, default=None if missing else default,
                                          from_file=missing)
    return out


def _yaml_number(v):
    """A YAML 1.1 string such as ``1e-3`` (which YAML reads as a string) as the number it means."""
    if isinstance(v, str):
        try:
            return float(v)
        except ValueError:
            return v
    return v


def _number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def check_value(s: Setting, value):
    """``value`` for setting ``s``, checked and normalised (an ``int`` for an integer setting, a
    ``float`` for a real one, also from an integer: ``rho=10``; a dict from its YAML text);
    ValueError naming the setting, what it must be and what it got."""
    ok, out = _check(s, value)
    if not ok:
        raise ValueError(f"{s.name} must be {s.requirement()}, got {show(value)}")
    return out


def _check(s: Setting, v) -> tuple[bool, Any]:
    if s.kind is bool:
        return isinstance(v, (bool, np.bool_)), bool(v) if isinstance(v, (bool, np.bool_)) else v
    if s.kind is str:
        return isinstance(v, str) and (not s.choices or v in s.choices), v
    if s.kind is dict:
        if isinstance(v, str):  # a mapping is a YAML string where it is a ROS parameter

            try:
                v = yaml.safe_load(v) or {}
            except yaml.YAMLError:
                return False, v
        if not isinstance(v, dict):
            return False, v
        v = {k: _yaml_number(x) for k, x in v.items()}
        if not all(_number(x) and math.isfinite(x) for x in v.values()):
            return False, v
        return True, {str(k): float(x) for k, x in v.items()}
    if not _number(v) or not math.isfinite(v):
        return False, v
    if s.kind is int:
        # an int as it is (a float compare loses integers above 2**53), a float only if integral
        if not isinstance(v, (int, np.integer)):
            if not float(v).is_integer():
                return False, v
        v = int(v)
    else:
        v = float(v)
    b = s.bounds
    return (b is None or v in b), v
