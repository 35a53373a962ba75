"""The Python API: name a problem, solve it (one start or a batch), launch it on the node graph.

The CLI, the nodes and the experiments call this. It imports the math (core, systems,
scenarios); only :mod:`.launcher` imports the nodes and the ROS 2 transport, and only on use.
"""

from .problems import resolve
from .solve import executed_terminal_error, sequential_reason, solve, solve_batch, summary, with_x0
from .spec import BUILD_KEYS, METHODS, NODE_KEYS, OPTION_KEYS, GraphSettings, InputError, Spec, split_overrides

__all__ = ["BUILD_KEYS", "METHODS", "NODE_KEYS", "OPTION_KEYS", "GraphSettings", "InputError", "Spec",
           "executed_terminal_error", "launch", "resolve", "sequential_reason", "solve", "solve_batch",
           "split_overrides", "summary", "with_x0"]


def launch(*args, **kwargs):
    """:func:`lca_ros.api.launcher.launch` (imported on first use: it brings in rclpy)."""
    from .launcher import launch as _launch

    return _launch(*args, **kwargs)
