"""Valid JSON only: what the project prints or publishes never holds ``NaN`` or ``Infinity``.

``json.dumps`` writes non-finite floats as the bare words ``NaN``/``Infinity``, which no strict
JSON reader accepts (a closed loop driven to infinity would print them). :func:`dumps` maps every
non-finite float (and numpy scalars and arrays) to ``null`` first and then dumps with
``allow_nan=False``.
"""

from __future__ import annotations

import json
import math

__all__ = ["finite", "dumps"]


def finite(obj):
    """``obj`` with every non-finite float replaced by None (numpy values as Python ones)."""
    if isinstance(obj, bool) or obj is None or isinstance(obj, (int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite(v) for v in obj]
    tolist = getattr(obj, "tolist", None)  # numpy arrays and scalars
    if callable(tolist):
        return finite(tolist())
    return obj


def dumps(obj, **kwargs) -> str:
    """``json.dumps`` of :func:`finite` ``(obj)``: always valid JSON."""
    return json.dumps(finite(obj), allow_nan=False, **kwargs)
