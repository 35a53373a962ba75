"""One solve of the node graph split across two hosts (:mod:`lca_ros.faults.netns`).

Host A runs the launcher with the planner and the dual (``lca-ros launch --nodes planner,dual``),
host B the tracker and the plant (``lca-ros run``, the plant waiting for the launcher), as on two
machines: discovery on loopback plus the other host as the one static peer
(``ROS_STATIC_PEERS``). Between the namespaces the samples go over UDP across the veth (the tests
check its counters and a capture; within one host Fast DDS uses shared memory).
:func:`solve_split` returns the launcher's JSON summary with the wall times and what crossed the
veth; a loss rule (``loss`` %, into host B) may be on for the whole run.

:class:`ServingSplit` is the same split for a serving graph (``--serve``: host A the serving
launcher with the planner and the dual, host B the managed tracker and plant), up across many
goals; each goal from a client on host A (``lca-ros solve SCENARIO --graph --json``), under a loss
rule of its own. The fault report's two-host and loss kinds share one per kind.
"""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import shutil
import signal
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

__all__ = ["HOST_A_NODES", "ServingSplit", "SplitError", "SplitRun", "host_env", "solve_split"]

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


def host_env(host: Host, hosts, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of the graph's processes on ``host`` of ``hosts`` (:class:`~.netns.TwoHosts` or
    :class:`~.netns.SwitchedHosts`): ``base`` (default ``os.environ``) with discovery on loopback plus
    the other hosts as static peers (``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` as
    env.py sets it; within one namespace Fast DDS still uses shared memory)."""
    env = dict(os.environ if base is None else base)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_STATIC_PEERS=";".join(hosts.peers(host)),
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


class ServingSplit(contextlib.AbstractContextManager):
    """``with ServingSplit(hosts, scenario, overrides) as g:`` a serving graph split across ``hosts``
    as :func:`solve_split` splits a launch, with one message key on both; up (every node active, the
    plant serving) when the block starts, stopped when it ends (SIGINT to the launcher, which
    deactivates and shuts down all four nodes; then what is left on host B). :meth:`solve` sends
    one goal. SplitError when it does not come up within ``timeout`` s."""

    def __init__(self, hosts: TwoHosts, scenario: str, overrides: dict | None = None,
                 log_dir: str | os.PathLike | None = None, timeout: float = 300.0) -> None:
        self.hosts, self.scenario, self.timeout = hosts, scenario, timeout
        self.overrides = {"graph_id": new_graph_id(), **dict(overrides or {})}
        self.log_dir = Path(log_dir or tempfile.mkdtemp(prefix="lca_ros_split_serving_"))
        self.launcher = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> "ServingSplit":
        self.log_dir.mkdir(parents=True, exist_ok=True)
        key_dir = self._stack.enter_context(tempfile.TemporaryDirectory(prefix="lca_ros_key_"))
        self.env = {**os.environ, KEY_ENV: str(write_key(Path(key_dir) / "graph.key", new_key()))}
        self._stack.callback(self.hosts.b.stop_processes)
        try:
            for name, command in remote_commands(HOST_A_NODES, self.scenario, overrides=self.overrides,
                                                 serve=True).items():
                with open(self.log_dir / f"b-{name}.log", "wb") as fh:
                    self.hosts.b.popen(_python_argv(command), env=host_env(self.hosts.b, self.hosts, self.env),
                                       stdin=subprocess.DEVNULL, stdout=fh, stderr=subprocess.STDOUT)
            self._out = self._stack.enter_context(open(self.log_dir / "a-launcher.out", "w+b"))
            self.launcher = self.hosts.a.popen(
                [sys.executable, "-m", "lca_ros", "launch", self.scenario, "--serve", *set_args(self.overrides),
                 "--nodes", ",".join(HOST_A_NODES), "--log-dir", str(self.log_dir / "a")],
                env=host_env(self.hosts.a, self.hosts, self.env), stdin=subprocess.DEVNULL,
                stdout=self._out, stderr=subprocess.STDOUT)
            self._stack.callback(self._stop_launcher)
            first = self.solve(timeout=self.timeout)  # the first goal waits for the graph to serve
            if first.returncode != 0:
                raise SplitError(f"the split serving graph's first goal exited {first.returncode}")
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc) -> None:
        self._stack.close()

    def alive(self) -> bool:
        """The launcher and host B's node processes all still run."""
        return self.launcher is not None and self.launcher.poll() is None and \
            all(p.poll() is None for p in self.hosts.b.procs)

    def solve(self, loss: int = 0, timeout: float = 300.0, ic: int = 0) -> SplitRun:
        """One goal (start ``ic``) from a client on host A, ``loss`` % of the UDP packets into host B
        dropped while it runs: the client's JSON summary (its ``wall_time_s`` the plant's request to
        final Dual), its exit code and wall time, what crossed the veth and what was dropped.
        SplitError when the client fails (exit other than 0 or 3) or passes ``timeout`` s."""
        client = [sys.executable, "-m", "lca_ros", "solve", self.scenario, "--ic", str(ic), "--graph", "--json",
                  "--graph-timeout", f"{timeout:g}"]
        self.hosts.set_loss(loss, "b")
        try:
            before, dropped_before = self.hosts.a.counters(), self.hosts.dropped("b")
            t0 = time.monotonic()
            proc = self.hosts.a.popen(client, env=host_env(self.hosts.a, self.hosts, self.env),
                                      stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True)
            try:
                out, err = proc.communicate(timeout=timeout + 30.0)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                out, err = proc.communicate()
                raise SplitError(f"the goal got no answer within {timeout:g} s; client:\n{err[-2000:]}"
                                 + self.logs()) from None
            finally:
                self.hosts.a.procs.remove(proc)
            wall = time.monotonic() - t0
            crossed, dropped = self.hosts.a.counters() - before, self.hosts.dropped("b") - dropped_before
        finally:
            self.hosts.clear_loss("b")
        if proc.returncode not in (0, 3):
            raise SplitError(f"the client exited {proc.returncode}:\n{err[-2000:]}" + self.logs())
        summary = json.loads(out)
        return SplitRun(summary, proc.returncode, wall, float(summary["wall_time_s"]), crossed, dropped)

    def logs(self) -> str:
        """The tails of host B's node logs and of the launcher's output."""
        self._out.flush()
        return _logs(self.log_dir) + f"\n--- launcher:\n{_tail(self.log_dir / 'a-launcher.out')}"

    def _stop_launcher(self) -> None:
        if self.launcher.poll() is None:
            os.killpg(self.launcher.pid, signal.SIGINT)
            try:
                self.launcher.wait(timeout=60)
            except subprocess.TimeoutExpired:
                pass
        self.hosts.a.stop_processes()


def _logs(log_dir: Path) -> str:
    return "".join(f"\n--- {p.name}:\n{_tail(p)}" for p in sorted(log_dir.glob("b-*.log")))
