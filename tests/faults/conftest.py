"""The fault trials run real node processes on loopback, on a session-private ROS_DOMAIN_ID."""

import os
import random

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_STATIC_PEERS", None)
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ["ROS_DOMAIN_ID"] = str(random.Random(os.getpid() * 104729).randint(100, 230))
