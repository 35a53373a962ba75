"""numpy <-> flat ``float64[]`` message fields, and dimension checks for ``lca_msgs``.

Matrices and trajectories travel as flat row-major ``float64[]`` fields next to their
declared dimensions (``horizon``, ``state_dim`` ...). Senders use :func:`to_field`;
receivers call :func:`check_dims` on every message (it raises a ``ValueError`` naming
the offending field, so a callback can log and drop a malformed message) and then
:func:`from_field` to get arrays back.
"""

from __future__ import annotations

import array as array_t
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

__all__ = ["to_field", "from_field", "check_dims", "expected_lengths", "ros_type"]


def ros_type(msg_or_type: Any) -> str:
    """``pkg/msg/Name`` of a generated message (or class): rosidl puts ``Name`` in ``pkg.msg._name``."""
    cls = msg_or_type if isinstance(msg_or_type, type) else type(msg_or_type)
    pkg, sub = cls.__module__.split(".")[:2]
    return f"{pkg}/{sub}/{cls.__name__}"


def _type_name(msg: Any) -> str:
    return ros_type(msg).split("/")[-1]


def to_field(array: Any, shape: Sequence[int] | None = None) -> array_t.array:
    """Flatten ``array`` row-major into an ``array('d')`` for a ``float64[]`` field (rclpy stores
    it as it is, where a list would be checked element by element).

    Parameters
    ----------
    array : array_like
        Values (any shape); ``None`` gives an empty field.
    shape : sequence of int, optional
        Expected shape; ValueError if ``array`` does not have it.
    """
    if array is None:
        return array_t.array("d")
    arr = np.asarray(array, dtype=np.float64)
    if shape is not None and arr.shape != tuple(shape):
        raise ValueError(f"expected array of shape {tuple(shape)}, got {arr.shape}")
    out = array_t.array("d")
    out.frombytes(np.ascontiguousarray(arr).tobytes())
    return out


def from_field(msg: Any, field: str, shape: Sequence[int]) -> np.ndarray:
    """Field ``field`` of ``msg`` as a float64 array of ``shape`` (row-major).

    Raises
    ------
    ValueError
        If the field does not hold ``prod(shape)`` values; the message names the field.
    """
    values = getattr(msg, field)
    shape = tuple(int(s) for s in shape)
    need = int(np.prod(shape)) if shape else 1
    if len(values) != need:
        raise ValueError(
            f"{_type_name(msg)}.{field}: expected {need} values for shape {shape}, "
            f"got {len(values)}"
        )
    return np.asarray(values, dtype=np.float64).reshape(shape)


def _reference(m: Any) -> dict[str, tuple[int, ...]]:
    n1 = m.horizon + 1
    return {"r": (n1 * m.ref_dim,), "a": (m.horizon * m.input_dim,)}


def _trajectory(m: Any) -> dict[str, tuple[int, ...]]:
    nm = m.horizon * m.input_dim
    out = {
        "x": ((m.horizon + 1) * m.state_dim,),
        "u": (nm,),
        "k_fb": (nm * m.state_dim,),
        "k_ff": (nm * m.ff_dim,),
    }
    if m.gain_type == "lqr_2dof":
        out["nu"] = (nm,)
    elif m.gain_type == "ilqr":
        out["nu"] = (0, nm)
    elif m.gain_type == "none":  # iteration 0: the initial iterate, no feedback law
        out.update(k_fb=(0,), k_ff=(0,), nu=(0,))
    else:
        raise ValueError(
            f"Trajectory.gain_type: expected 'lqr_2dof', 'ilqr' or 'none', got {m.gain_type!r}"
        )
    return out


def _dual(m: Any) -> dict[str, tuple[int, ...]]:
    return {"v": ((m.horizon + 1) * m.ref_dim,), "w": (m.horizon * m.input_dim,)}


def _plant_state(m: Any) -> dict[str, tuple[int, ...]]:
    return {"x": (m.state_dim,), "u": (m.input_dim,)}


def _solve_request(m: Any) -> dict[str, tuple[int, ...]]:
    out = {"x0": (m.state_dim,)}
    if m.input_dim == 0 and len(m.u_init):
        raise ValueError("SolveRequest.u_init: must be empty when input_dim is 0")
    if m.input_dim and len(m.u_init) % m.input_dim:
        raise ValueError(
            f"SolveRequest.u_init: length {len(m.u_init)} is not a multiple of "
            f"input_dim={m.input_dim}"
        )
    return out


_RULES: dict[str, Callable[[Any], dict[str, tuple[int, ...]]]] = {
    "lca_msgs/msg/Reference": _reference,
    "lca_msgs/msg/Trajectory": _trajectory,
    "lca_msgs/msg/Dual": _dual,
    "lca_msgs/msg/PlantState": _plant_state,
    "lca_msgs/msg/SolveRequest": _solve_request,
}


def expected_lengths(msg: Any) -> dict[str, tuple[int, ...]]:
    """Allowed lengths of each array field of an ``lca_msgs`` message, from its dims."""
    rule = _RULES.get(ros_type(msg))
    if rule is None:
        raise TypeError(f"no dimension rules for {type(msg).__name__}")
    return rule(msg)


def check_dims(msg: Any, finite: bool = True) -> None:
    """Check that every array field of an ``lca_msgs`` message matches its declared dims.

    Parameters
    ----------
    msg : lca_msgs message
        Reference, Trajectory, Dual, PlantState or SolveRequest.
    finite : bool
        Also reject NaN/inf values in the checked fields.

    Raises
    ------
    ValueError
        On the first mismatch, naming the field, e.g.
        ``"Reference.r: expected 33 values from the declared dimensions, got 30"``.
    """
    for field, allowed in expected_lengths(msg).items():
        values = getattr(msg, field)
        if len(values) not in allowed:
            want = " or ".join(str(a) for a in allowed)
            raise ValueError(
                f"{_type_name(msg)}.{field}: expected {want} values from the declared "
                f"dimensions, got {len(values)}"
            )
        if finite and len(values) and not np.all(np.isfinite(values)):
            raise ValueError(f"{_type_name(msg)}.{field}: contains NaN or inf")
