"""Test-wide settings and fixtures. Every DDS participant the tests start stays on loopback,
whatever the calling shell says."""

import os
import signal
import subprocess

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)


class ProcessGroup:
    """Child processes, each in its own process group, all stopped at teardown (no orphans)."""

    def __init__(self) -> None:
        self.procs: list[tuple[subprocess.Popen, int]] = []

    def start(self, argv, env=None, cwd=None, stop_signal=signal.SIGTERM) -> subprocess.Popen:
        proc = subprocess.Popen(argv, env=env, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, start_new_session=True)
        self.procs.append((proc, stop_signal))
        return proc

    def stop_all(self, timeout: float = 10.0) -> None:
        for proc, sig in self.procs:
            if proc.poll() is None:
                os.killpg(proc.pid, sig)
        for proc, _ in self.procs:
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()
            for stream in (proc.stdout, proc.stderr):
                if stream is not None:
                    stream.close()


@pytest.fixture
def processes():
    group = ProcessGroup()
    yield group
    group.stop_all()
