"""Test-wide settings: every DDS participant the tests start stays on loopback."""

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.pop("ROS_STATIC_PEERS", None)
