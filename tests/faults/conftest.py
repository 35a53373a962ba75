"""Fault tests: real node processes; loopback or the test's own network namespaces only, on a
session-private ROS_DOMAIN_ID. Everything needing root, ``ip netns`` or nftables skips with the
reason where that is missing."""

from __future__ import annotations

import os

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)


@pytest.fixture(scope="session")
def netns_missing():
    """None where two network namespaces with nftables can be made here, else why not."""
    from lca_ros.faults.netns import missing

    return missing()


@pytest.fixture
def needs_netns(netns_missing):
    if netns_missing:
        pytest.skip(netns_missing)
