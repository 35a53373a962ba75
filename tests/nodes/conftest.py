"""Fixtures for the node-graph tests: real rclpy processes, loopback only, a private domain.

Every participant stays on loopback (discovery range forced to LOCALHOST, no static peers) and
a session-private ROS_DOMAIN_ID keeps concurrent test runs apart. Processes started by a test
are killed (process group) at teardown, even when the test fails.
"""

from __future__ import annotations

import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)


def child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["PYTHONUNBUFFERED"] = "1"
    env["PYTHONFAULTHANDLER"] = "1"  # SIGABRT dumps every thread's stack: see _stop_or_explain
    return env


def alive(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, ProcessLookupError, IndexError):
        return False


@pytest.fixture
def cli(processes):
    """Start ``python -m lca_ros ARGS...`` in its own process group; all stopped (SIGINT) at teardown."""
    def start(*args: str, sigint_ignored: bool = False, env: dict | None = None):
        # with sigint_ignored, as a background job of a script: SIGINT ignored across the exec
        # (a small exec wrapper: preexec_fn would fork a process that runs JAX threads); env: more variables
        pre = ["-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                     "os.execv(sys.executable, [sys.executable, *sys.argv[1:]])"] if sigint_ignored else []
        return processes.start([sys.executable, *pre, "-m", "lca_ros", *args], env={**child_env(), **(env or {})},
                               cwd=REPO, stop_signal=signal.SIGINT)

    return start


@pytest.fixture(scope="module")
def module_cli(module_processes):
    """:func:`cli` for processes a module's tests share (stopped, SIGINT, after its last test)."""
    def start(*args: str):
        return module_processes.start([sys.executable, "-m", "lca_ros", *args], env=child_env(), cwd=REPO,
                                      stop_signal=signal.SIGINT)

    return start


@pytest.fixture
def run_cli():
    """Run ``python -m lca_ros ARGS...`` to completion; returns the CompletedProcess."""

    def _run(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
        return subprocess.run([sys.executable, "-m", "lca_ros", *args], env=child_env(), cwd=REPO,
                              capture_output=True, text=True, timeout=timeout)

    return _run


@pytest.fixture
def pid_alive():
    return alive


def wait_stderr(proc, pattern: str, timeout: float = 180.0, lines: list | None = None) -> re.Match:
    """The first line of ``proc``'s stderr matching ``pattern`` (AssertionError with what was read)."""
    deadline = time.monotonic() + timeout
    seen = lines if lines is not None else []
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stderr], [], [], 0.2)
        if ready:
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        elif proc.poll() is not None:
            break
    raise AssertionError(f"no line matching {pattern!r}; stderr so far:\n{''.join(seen)}")


@pytest.fixture(name="wait_stderr", scope="session")
def wait_stderr_fixture():
    return wait_stderr


@pytest.fixture
def node_env():
    """The environment a test's node process starts with (loopback, the private domain)."""
    return child_env()
