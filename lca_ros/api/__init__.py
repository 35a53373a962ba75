"""The Python API: name a problem, solve it (one start or a batch), launch it on the node graph.

The CLI, the nodes and the experiments call this. It imports the math (core, systems,
scenarios); only :mod:`.launcher` imports the nodes and the ROS 2 transport. The names below are
loaded on first use (``solve`` imports JAX, ``launch`` rclpy), so that a module of
the package, e.g. :mod:`.jsonsafe`, can be imported without either (``lca-ros --help``).
"""

from __future__ import annotations

import importlib

__all__ = ["BUILD_KEYS", "METHODS", "NODE_KEYS", "OPTION_KEYS", "GraphSettings", "InputError", "Spec",
           "closed_loop", "executed_terminal_error", "launch", "resolve", "sequential_reason", "solve", "solve_batch",
           "split_overrides", "summary", "with_x0"]

#: where each name lives
_HOME = {"resolve": "problems", "launch": "launcher", "closed_loop": "solving",
         **dict.fromkeys(("executed_terminal_error", "sequential_reason", "solve", "solve_batch", "summary",
                          "with_x0"), "solving"),
         **dict.fromkeys(("BUILD_KEYS", "METHODS", "NODE_KEYS", "OPTION_KEYS", "GraphSettings", "InputError", "Spec",
                          "split_overrides"), "spec")}


def __getattr__(name: str):
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_HOME[name]}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted([*globals(), *__all__])
