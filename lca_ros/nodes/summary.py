"""The plant summary's schema: what the launcher takes from ``/lca/plant/summary``.

The plant publishes its closed-loop summary as JSON (:meth:`lca_ros.nodes.plant.PlantNode.summary`).
Anyone on the domain can publish a ``std_msgs/String`` there, so the launcher parses it with
:func:`checked_summary`: a JSON object with every key of :data:`SUMMARY_FIELDS`, each of its type
(numbers may be null: :mod:`lca_ros.jsonsafe` writes a non-finite value so), ``steps`` >= 0.
"""

from __future__ import annotations

import json

__all__ = ["SUMMARY_FIELDS", "checked_summary"]

_NUMBER = (int, float)
#: key -> the types its value may have (None: JSON null, a non-finite number)
SUMMARY_FIELDS = {
    "terminal_error": (*_NUMBER, type(None)),
    "success": (bool,),
    "rms_tracking_error": (*_NUMBER, type(None)),
    "constraint_violations": (int,),
    "max_violation": (*_NUMBER, type(None)),
    "steps": (int,),
    "mpc_solves": (int,),
    "mpc_overruns": (int,),
    "stop_reason": (str,),
    "non_finite": (dict, type(None)),
    "x_final": (list,),
}


def checked_summary(text: str) -> dict:
    """``text`` parsed as a plant summary; ValueError (one line: what is wrong) otherwise."""
    if not isinstance(text, str) or len(text) > 1_000_000:
        raise ValueError("not a plant summary (not a string of at most 1 MB)")
    try:
        s = json.loads(text)
    except (ValueError, RecursionError) as e:  # json.JSONDecodeError is a ValueError
        raise ValueError(f"not JSON ({str(e)[:80]})") from None
    if not isinstance(s, dict):
        raise ValueError(f"not a JSON object but {type(s).__name__}")
    missing = [k for k in SUMMARY_FIELDS if k not in s]
    if missing:
        raise ValueError(f"not a plant summary: no {', '.join(missing)}")
    for key, types in SUMMARY_FIELDS.items():
        v = s[key]
        if not isinstance(v, types) or (bool not in types and isinstance(v, bool)):
            raise ValueError(f"not a plant summary: {key} is {type(v).__name__}")
    if s["steps"] < 0 or s["mpc_solves"] < 0:
        raise ValueError("not a plant summary: negative counts")
    if not all(isinstance(v, _NUMBER + (type(None),)) and not isinstance(v, bool) for v in s["x_final"]):
        raise ValueError("not a plant summary: x_final holds non-numbers")
    return s
