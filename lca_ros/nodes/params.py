"""The nodes' ROS parameters, derived from the settings' declarations (:mod:`lca_ros.core.settings`).

Each node declares as ROS parameters the settings it owns: ``/lca/dual`` and ``/lca/tracker`` the
:class:`~lca_ros.core.options.ADMMOptions` fields of owner ``dual`` / ``tracker``, ``/lca/plant``
the :class:`~lca_ros.core.plant.PlantSettings` (read-only), every node ``graph_id``
(:class:`~lca_ros.api.spec.GraphSettings`). The descriptor's type is the setting's (a mapping is a
YAML string parameter), its range the declared interval (an open end one ulp inside, an unbounded
one the type's largest value), its description the setting's doc. A value is checked by the one
validator, :func:`~lca_ros.core.settings.check_value`, at start (every value the node's ROS
arguments or ``--set`` give, before it declares the first) and at run time (the set-parameters
callback: a refusal carries the reason); an integer given for a real setting is taken as that
number at start and at run time (:class:`~lca_ros.graph.node.RosNode`'s pre-set callback).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Mapping

from ..api.spec import GraphSettings
from ..core.options import ADMMOptions
from ..core.plant_settings import PlantSettings
from ..core.robot_settings import RobotSettings
from ..core.settings import Setting, check_value, settings_of
from ..graph.topics import NODES
from ..scenarios import plant_settings

__all__ = ["DECLARED", "declare", "node_settings", "owned", "ros_range", "validator", "with_params"]

#: Every setting a node can own, by name.
DECLARED: dict[str, Setting] = {**settings_of(ADMMOptions), **settings_of(PlantSettings), **settings_of(GraphSettings),
                                 **settings_of(RobotSettings)}
_OPTIONS = set(settings_of(ADMMOptions))
_INT64 = (-(2**63), 2**63 - 1)


def owned(role: str) -> dict[str, Setting]:
    """The settings node ``role`` declares as ROS parameters, in declaration order."""
    return {k: s for k, s in DECLARED.items() if s.owner == role or (s.owner == "all" and role in NODES)}


def ros_range(s: Setting) -> tuple | None:
    """``(from, to)`` of the ROS descriptor's (inclusive) range for ``s``, or None (no range)."""
    b = s.bounds
    if b is None or s.kind not in (int, float):
        return None
    if s.kind is int:
        return (_INT64[0] if b.lo is None else b.lo + b.lo_open, _INT64[1] if b.hi is None else b.hi - b.hi_open)
    lo = -sys.float_info.max if b.lo is None else (math.nextafter(b.lo, math.inf) if b.lo_open else b.lo)
    hi = sys.float_info.max if b.hi is None else (math.nextafter(b.hi, -math.inf) if b.hi_open else b.hi)
    return float(lo), float(hi)


def declare(node, role: str, values: Mapping | object) -> dict:
    """Declare the settings ``role`` owns on ``node`` and return ``{name: value}``: the node's
    override (its ROS arguments, then ``--set``: :meth:`~lca_ros.graph.node.RosNode.override`)
    over ``values`` (a mapping or an object with those attributes: the options) over the declared
    default. Every value is checked before the first is declared (ValueError naming it)."""
    get = values.get if isinstance(values, Mapping) else (lambda k, d: getattr(values, k, d))
    defaults = {}
    for name, s in owned(role).items():
        defaults[name] = check_value(s, get(name, s.default))
        raw = node.override(name, defaults[name])
        try:
            check_value(s, raw)
        except ValueError as e:  # the user's --ros-args: said as ROS says it, with what it must be
            number = isinstance(raw, (int, float)) and not isinstance(raw, bool)
            kind = "out of range" if number and (s.kind is float or float(raw).is_integer()) else \
                f"expected {s.kind.__name__}"
            raise ValueError(f"parameter {name!r}: {kind} ({e})") from None
    return {name: node.declare_parameter(name, defaults[name], s.doc, ros_range(s), s.read_only)
            for name, s in owned(role).items()}


def current(node, role: str) -> dict:
    """The node's values now of the settings ``role`` owns (a mapping parsed from its YAML)."""
    return {name: check_value(s, node.get_parameter(name)) for name, s in owned(role).items()}


def with_params(options: ADMMOptions, node, role: str) -> ADMMOptions:
    """``options`` with the node's current values of the ADMM options ``role`` owns."""
    return dataclasses.replace(options, **{k: v for k, v in current(node, role).items() if k in _OPTIONS})


def validator(node, role: str, options: ADMMOptions | None = None):
    """A set-parameters check for node ``role``: the reason to refuse ``{name: new value}``
    (a value its setting refuses, or options that refuse the combination), or None."""
    declared = owned(role)

    def check(new: dict) -> str | None:
        try:
            checked = {k: check_value(declared[k], v) for k, v in new.items() if k in declared}
            if options is not None:
                merged = {**current(node, role), **checked}
                dataclasses.replace(options, **{k: v for k, v in merged.items() if k in _OPTIONS})
        except (TypeError, ValueError) as e:
            return str(e)
        return None

    return check


def node_settings(values: dict) -> tuple[PlantSettings, GraphSettings]:
    """The plant's settings (over ``sim/plant.yaml``) and the graph's among ``values`` (``--set``,
    ``--ros-args``), checked before any node starts; ValueError naming the first bad one."""
    plant = {k: v for k, v in values.items() if k in settings_of(PlantSettings)}
    graph = {k: v for k, v in values.items() if k in settings_of(GraphSettings)}
    return plant_settings(plant), GraphSettings(**graph)
