"""``lca-ros param list|get|set|dump NODE [NAME [VALUE]]`` through the node's rclpy parameter
services, and the check of a ROS parameters file.

The same services ``ros2 param`` uses (``NODE/list_parameters``, ``describe_parameters``,
``get_parameters``, ``set_parameters``), called with rclpy's ``AsyncParameterClient``. ``set``
reports the service's result: a refused value gives the node's reason and a non-zero exit.
``dump`` prints what ``ros2 param dump`` prints (``{NODE: {ros__parameters: {...}}}``, keys
sorted, block style), a file ``--params-file`` loads back.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import (
    PARAMETER_SEPARATOR_STRING,
    Parameter,
    parameter_dict_from_yaml_file,
    parameter_value_to_python,
)
from rclpy.parameter_client import AsyncParameterClient
from rclpy.validate_namespace import validate_namespace
from rclpy.validate_node_name import validate_node_name

from .introspect import _tool_node
from .node import Asking

__all__ = ["ParamError", "check_node_name", "param_dump", "param_list", "param_get", "param_set", "parse_value",
           "read_params_file"]


class ParamError(RuntimeError):
    """A parameter request that failed: ``code`` 2 for a bad request / refusal, 1 for no answer."""

    def __init__(self, message: str, code: int = 2) -> None:
        super().__init__(message)
        self.code = code


def parse_value(text: str) -> Any:
    """A command-line value as ``ros2 param set`` reads it (YAML: ``10`` int, ``1e-3`` float, ``true``)."""

    value = yaml.safe_load(text)
    if isinstance(value, str):
        try:
            return float(value)  # YAML 1.1 reads "1e-3" as a string
        except ValueError:
            return value
    return value


def check_node_name(name: str) -> str:
    """``name`` if it is a valid full node name (``/lca/dual``), else ParamError (code 2) with the reason."""
    ns, _, base = name.rpartition("/")
    try:
        validate_namespace(ns or "/")
        validate_node_name(base)
    except Exception as e:  # noqa: BLE001  (rclpy raises its Invalid*Exception)
        why = str(e).splitlines()[0].split(": ", 1)[-1].rstrip(":")
        raise ParamError(f"invalid node name {name!r}: {why}") from None
    if not name.startswith("/"):
        raise ParamError(f"invalid node name {name!r}: a full node name starts with '/' (e.g. /lca/dual)")
    return name


class _Client:
    def __init__(self, node_name: str, timeout: float) -> None:
        self.timeout = timeout
        check_node_name(node_name)
        self.node = _tool_node()
        self.name = node_name
        self.client = AsyncParameterClient(self.node.rclpy_node, node_name)
        if not self.client.wait_for_services(timeout_sec=timeout):
            self.node.shutdown()
            raise ParamError(f"node {node_name} offers no parameter services within {timeout:g} s "
                             f"(is it running? `lca-ros node list`)", code=1)

    def call(self, request: Callable):
        """``request()`` (one of the client's calls, returning its future) answered, asked again while
        unanswered (:class:`~.node.Asking`: a response can be lost before the server has discovered this
        new client; asking again is harmless: each is a query, or a set of the same value); ParamError
        once ``timeout`` passes."""
        start, asking = time.monotonic(), Asking(request)
        while (answer := asking.poll()) is None:
            if time.monotonic() - start > self.timeout:
                raise ParamError(f"node {self.name} did not answer within {self.timeout:g} s", code=1)
            self.node.spin_once(0.05)
        return answer

    def close(self) -> None:
        self.node.shutdown()


def _value(pv) -> Any:
    return parameter_value_to_python(pv)


def param_list(node_name: str, timeout: float = 5.0) -> dict[str, dict]:
    """``{name: {"value", "type", "description", "read_only", "range"}}`` of every parameter."""
    c = _Client(node_name, timeout)
    try:
        names = sorted(c.call(c.client.list_parameters).result.names)
        descs = c.call(lambda: c.client.describe_parameters(names)).descriptors
        values = c.call(lambda: c.client.get_parameters(names)).values
    finally:
        c.close()
    out = {}
    for name, d, v in zip(names, descs, values):
        rng = (d.floating_point_range or d.integer_range)
        out[name] = {"value": _value(v), "description": d.description, "read_only": bool(d.read_only),
                     "range": [rng[0].from_value, rng[0].to_value] if rng else None}
    return out


def param_get(node_name: str, name: str, timeout: float = 5.0) -> Any:
    c = _Client(node_name, timeout)
    try:
        values = c.call(lambda: c.client.get_parameters([name])).values
    finally:
        c.close()
    if not values or values[0].type == ParameterType.PARAMETER_NOT_SET:
        raise ParamError(f"{node_name} has no parameter {name!r}")
    return _value(values[0])


def param_set(node_name: str, name: str, value: Any, timeout: float = 5.0) -> None:
    """Set ``name``; ParamError with the node's reason when it refuses."""

    c = _Client(node_name, timeout)
    try:
        current = c.call(lambda: c.client.get_parameters([name])).values
        if current and current[0].type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int) \
                and not isinstance(value, bool):
            value = float(value)  # `param set /lca/dual rho 10`, as a user means it
        try:
            param = Parameter(name, value=value)
        except TypeError as e:
            raise ParamError(f"{name}: unsupported value {value!r} ({e})") from None
        result = c.call(lambda: c.client.set_parameters([param])).results[0]
    finally:
        c.close()
    if not result.successful:
        raise ParamError(f"{node_name}: setting {name} to {value!r} refused: {result.reason or 'no reason given'}")


def param_dump(node_name: str, timeout: float = 5.0) -> str:
    """Every parameter of ``node_name`` as ``ros2 param dump`` prints it (dotted names nested)."""
    c = _Client(node_name, timeout)
    try:
        names = sorted(c.call(c.client.list_parameters).result.names)
        values = c.call(lambda: c.client.get_parameters(names)).values if names else []
    finally:
        c.close()
    params: dict = {}
    for name, v in zip(names, values):
        *groups, leaf = name.split(PARAMETER_SEPARATOR_STRING)
        here = params
        for g in groups:
            here = here.setdefault(g, {})
        value = _value(v)
        here[leaf] = list(value) if isinstance(value, (tuple, list)) or hasattr(value, "tolist") else value
    return yaml.dump({node_name: {"ros__parameters": params}}, default_flow_style=False)


def read_params_file(path) -> Path:
    """``path`` (absolute) if it is a ROS parameters file (``NODE: {ros__parameters: {...}}``
    sections), else ValueError naming what is wrong; the nodes check the values themselves."""
    path = Path(path).expanduser().resolve()
    try:
        parameter_dict_from_yaml_file(str(path))
    except OSError as e:
        raise ValueError(f"--params-file {path}: {e.strerror or e}") from None
    except (RuntimeError, yaml.YAMLError, AttributeError, TypeError) as e:
        raise ValueError(f"--params-file {path}: not a ROS parameters file ({str(e).splitlines()[0]})") from None
    return path
