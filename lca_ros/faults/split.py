"""One solve of the node graph split across two hosts (:mod:`lca_ros.faults.netns`).

Host A runs the launcher with the planner and the dual (``lca-ros launch --nodes planner,dual``),
host B the tracker and the plant (``lca-ros run``, the plant waiting for the launcher), as on two
machines: discovery on loopback plus the other host as the one static peer
(``ROS_STATIC_PEERS``). Between the namespaces the samples go over UDP across the veth (the tests
check its counters and a capture; within one host Fast DDS uses shared memory).
:func:`solve_split` returns the launcher's JSON summary with the wall times and what crossed the
veth; a loss rule (``loss`` %, into host B) may be on for the whole run.
"""

from __future__ import annotations

import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..api.processes import remote_commands, set_args
from ..api.spec import new_graph_id
from ..graph.auth import KEY_ENV, new_key, write_key
from .netns import Host, LinkCounters, TwoHosts

__all__ = ["HOST_A_NODES", "SplitError", "SplitRun", "host_env", "solve_split"]

#: the nodes of host A (with the launcher); host B runs the others
HOST_A_NODES = ("planner", "dual")


class SplitError(RuntimeError):
    """The split solve failed or timed out; the message holds the launcher's stderr and log tails."""


@dataclass(frozen=True)
class SplitRun:
    """A split solve: the launcher's summary (``lca-ros launch --json``), its exit code, the wall time
    of the launcher command, the graph's solve time (request to final Dual, ``graph.solve_time_s``),
    host A's veth counters over the run and the packets the loss rule dropped."""

    summary: dict
    returncode: int
    wall_s: float
    solve_s: float
    crossed: LinkCounters
    dropped: int


def host_env(host: Host, hosts: TwoHosts, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of the graph's processes on ``host``: ``base`` (default ``os.environ``) with
    discovery on loopback plus the other host as static peer (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` as
    env.py sets it; within one namespace Fast DDS still uses shared memory)."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=hosts.peer(host).address,
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4", PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def _python_argv(command: str) -> list[str]:
    """``lca-ros ARGS`` (a :func:`lca_ros.api.launcher.remote_commands` line) as this Python's ``-m lca_ros``."""
    argv = shlex.split(command)
    return [sys.executable, "-m", "lca_ros", *argv[1:]]


def _tail(path: Path, lines: int = 10) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])
    except OSError:
        return "(no log)"


def solve_split(hosts: TwoHosts, scenario: str, ic: int = 0, seed: int = 0, overrides: dict | None = None,
                loss: int = 0, timeout: float = 300.0, log_dir: str | os.PathLike | None = None,
                env: Mapping[str, str] | None = None, launcher_args: Sequence[str] = ()) -> SplitRun:
    """Run ``scenario`` once on the graph split across ``hosts`` (see the module docstring), with
    ``loss`` % of the UDP packets entering host B dropped (``launcher_args``: more ``lca-ros launch``
    arguments, e.g. ``--record DIR``), both hosts' processes with one message key (a new key file
    named in ``LCA_ROS_KEY_FILE``, as a copy on each machine); SplitError when the launcher fails
    (exit other than 0 or 3) or does not finish within ``timeout`` s."""

    log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lca_ros_split_"))
    log_dir.mkdir(parents=True, exist_ok=True)
    key_dir = tempfile.mkdtemp(prefix="lca_ros_key_")  # one message key on both hosts, as a copied key file
    try:
        env = {**dict(os.environ if env is None else env), KEY_ENV: str(write_key(Path(key_dir) / "graph.key",
                                                                                 new_key()))}
        return _solve_split(hosts, scenario, ic, seed, overrides, loss, timeout, log_dir, env, launcher_args)
    finally:
        shutil.rmtree(key_dir, ignore_errors=True)


def _solve_split(hosts: TwoHosts, scenario: str, ic: int, seed: int, overrides: dict | None, loss: int,
                 timeout: float, log_dir: Path, env: Mapping[str, str], launcher_args: Sequence[str]) -> SplitRun:
    """:func:`solve_split` in ``env`` (which names the key file)."""
    overrides = {"graph_id": new_graph_id(), **dict(overrides or {})}  # one graph id on both hosts
    launcher = [sys.executable, "-m", "lca_ros", "launch", scenario, "--ic", str(ic), "--seed", str(seed),
                *set_args(overrides), "--nodes", ",".join(HOST_A_NODES), "--json",
                "--log-dir", str(log_dir / "a"), *launcher_args]
    hosts.set_loss(loss, "b")
    try:
        before = hosts.a.counters()
        dropped_before = hosts.dropped("b")
        t0 = time.monotonic()
        started = []
        for name, command in remote_commands(HOST_A_NODES, scenario, ic, seed, overrides).items():
            with open(log_dir / f"b-{name}.log", "wb") as fh:
                started.append(hosts.b.popen(_python_argv(command), env=host_env(hosts.b, hosts, env),
                                             stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT))
        proc = hosts.a.popen(launcher, env=host_env(hosts.a, hosts, env), stdin=subprocess.DEVNULL,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            hosts.a.stop_processes()
            out, err = proc.communicate()
            raise SplitError(f"the split solve did not finish within {timeout:g} s; launcher:\n{err[-2000:]}"
                             + _logs(log_dir)) from None
        wall = time.monotonic() - t0
        crossed = hosts.a.counters() - before
        dropped = hosts.dropped("b") - dropped_before
    finally:
        hosts.b.stop_processes()
        hosts.clear_loss("b")
    if proc.returncode not in (0, 3):
        raise SplitError(f"the launcher exited {proc.returncode}:\n{err[-2000:]}" + _logs(log_dir))
    summary = json.loads(out)
    return SplitRun(summary, proc.returncode, wall, float(summary["graph"]["solve_time_s"]), crossed, dropped)


def _logs(log_dir: Path) -> str:
    return "".join(f"\n--- {p.name}:\n{_tail(p)}" for p in sorted(log_dir.glob("b-*.log")))
