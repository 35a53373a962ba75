"""The graph's node processes: their command lines, and :class:`NodeProcesses`, which starts them
(each in its own process group, its log in a file) and stops every group on the way out, whatever
the way out (success, a fault, SIGTERM, Ctrl-C)."""

from __future__ import annotations

import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from ..graph.topics import NAMESPACE, NODES, node_name
from .spec import InputError

__all__ = ["NodeProcesses", "check_nodes", "graph_command", "node_command", "node_ros_args", "remote_commands",
           "set_args"]


def set_args(overrides: dict) -> list[str]:
    out = []
    for k, v in overrides.items():
        out += ["--set", f"{k}={json.dumps(v.tolist() if isinstance(v, np.ndarray) else v)}"]
    return out


def node_ros_args(name: str, namespace: str = NAMESPACE, params_file=None, ros_args=(),
                  graph_id: int | None = None, serve: bool = False) -> list[str]:
    """The ROS arguments the launcher gives node ``name``: its namespace (``-r __ns:=``, when not
    the default), the user's params file and ROS arguments, then what the launcher decides, last so
    that no params file overrides it (rcl: a later override wins): ``graph_id`` and, for the
    plant of a one-shot launch, ``wait_launcher`` (a serving plant waits for goals, not for the launcher)."""
    out = ["-r", f"__ns:={namespace}"] if namespace != NAMESPACE else []
    out += ["--params-file", str(params_file)] if params_file else []
    out += [a for a in ros_args if a != "--ros-args"]
    out += ["-p", f"graph_id:={int(graph_id)}"] if graph_id is not None else []
    out += ["-p", "wait_launcher:=true"] if name == "plant" and not serve else []
    return ["--ros-args", *out]


def node_command(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                 mpc: bool = False, ros_args=(), serve: bool = False) -> list[str]:
    """The command line of node ``name`` (``python -m lca_ros run NAME TARGET ... --ros-args ...``;
    ``serve``: a managed node of a serving graph)."""
    cmd = [sys.executable, "-m", "lca_ros", "run", name, target, "--ic", str(ic), "--seed", str(seed)]
    cmd += set_args(dict(overrides or {}))
    if name == "plant" and mpc:
        cmd.append("--mpc")
    if serve:
        cmd.append("--serve")
    return cmd + list(ros_args)


def graph_command(name: str, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                  mpc: bool = False, namespace: str = NAMESPACE, params_file=None, ros_args=(),
                  serve: bool = False) -> list[str]:
    """:func:`node_command` of node ``name`` of a launch: the ``--set`` pairs but ``graph_id``, which
    goes with the launcher's ROS arguments (:func:`node_ros_args`)."""
    overrides = dict(overrides or {})
    graph_id = overrides.pop("graph_id", None)
    return node_command(name, target, ic, seed, overrides, mpc,
                        node_ros_args(name, namespace, params_file, ros_args, graph_id, serve), serve)


def check_nodes(nodes) -> tuple[str, ...]:
    """The nodes ``launch`` starts itself (``--nodes planner,dual``): a non-empty subset of
    :data:`~lca_ros.graph.topics.NODES` without repeats, in graph order; InputError otherwise."""
    names = [n.strip() for n in (nodes.split(",") if isinstance(nodes, str) else nodes)]
    unknown = [n for n in names if n not in NODES]
    if unknown or not names or len(set(names)) != len(names):
        raise InputError(f"--nodes takes a comma-separated subset of {','.join(NODES)} without repeats, "
                         f"got {','.join(names)!r}")
    return tuple(n for n in NODES if n in names)


def remote_commands(nodes, target: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                    mpc: bool = False, namespace: str = NAMESPACE, params_file=None, ros_args=(),
                    serve: bool = False) -> dict[str, str]:
    """``{node: "lca-ros run NODE ..."}`` for every node of the graph not in ``nodes``: what to start
    on another machine (the plant waits for this launcher there, as it does when started here)."""
    out = {}
    for name in NODES:
        if name not in nodes:
            cmd = graph_command(name, target, ic, seed, overrides, mpc, namespace, params_file, ros_args, serve)
            out[name] = shlex.join(["lca-ros", *cmd[3:]])
    return out


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return ""


class NodeProcesses:
    """``with NodeProcesses(log_dir, env) as procs:`` :meth:`start` nodes; every process group is
    stopped (SIGTERM, then SIGKILL after ``grace`` s) when the block ends."""

    def __init__(self, log_dir: Path, env: dict, grace: float = 5.0, namespace: str = NAMESPACE) -> None:
        self.log_dir, self.env, self.grace, self.namespace = Path(log_dir), env, grace, namespace
        self.procs: dict[str, subprocess.Popen] = {}

    def __enter__(self) -> "NodeProcesses":
        return self

    def __exit__(self, *exc) -> None:
        _stop(self.procs, self.grace)

    def log(self, name: str) -> Path:
        return self.log_dir / f"{name}.log"

    def start(self, name: str, command: list[str]) -> int:
        """Start node ``name`` (its output into :meth:`log`); returns its pid."""
        with open(self.log(name), "wb") as fh:
            self.procs[name] = subprocess.Popen(command, stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT,
                                                env=self.env, start_new_session=True)
        return self.procs[name].pid

    def pids(self) -> dict[str, int]:
        return {node_name(k, self.namespace): p.pid for k, p in self.procs.items()}

    def died(self) -> tuple[str, int] | None:
        """``(name, exit code)`` of a node that has exited, or None."""
        for name, proc in self.procs.items():
            rc = proc.poll()
            if rc is not None:
                return name, rc
        return None

    def tail(self, name: str, lines: int = 15) -> str:
        return _tail(self.log(name), lines)


def _stop(procs: dict, grace: float = 5.0) -> None:
    """SIGTERM every process group, then SIGKILL what is left; reap them all."""
    for proc in procs.values():
        if proc.poll() is None:
            try:
                os.killpg(proc.pid, signal.SIGTERM)
                os.killpg(proc.pid, signal.SIGCONT)  # a stopped (frozen) node handles its SIGTERM too
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + grace
    for proc in procs.values():
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
    for proc in procs.values():
        try:  # the group too: anything a node spawned
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        proc.wait()
