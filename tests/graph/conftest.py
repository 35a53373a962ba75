"""Fixtures for the graph tests: loopback-only DDS on a private domain, child processes.

Every participant (in-process or in a child process) is confined to loopback: the
discovery range is forced to LOCALHOST, static peers are removed and a session-private
ROS_DOMAIN_ID keeps concurrent test runs apart. Child processes are started in their own
process group and always killed at teardown, even when a test fails.
"""

from __future__ import annotations

import os
import random
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PROC = Path(__file__).with_name("graph_proc.py")

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid()).randint(100, 230))
# Also guard any participant created outside lca_ros.graph.Context (same loopback config).
from lca_ros.graph.config import participant_config_xml  # noqa: E402

os.environ["CYCLONEDDS_URI"] = participant_config_xml()


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    env["PYTHONUNBUFFERED"] = "1"
    return env


@pytest.fixture
def spawn(processes):
    """Start ``graph_proc.py <role> args...`` as a child process; all are stopped at teardown."""
    return lambda *args: processes.start([sys.executable, str(PROC), *args], env=_child_env())
