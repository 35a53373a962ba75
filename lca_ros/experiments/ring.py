"""The transport floor of the graph: three processes passing one message around a ring.

Each member takes a ``lca_msgs/Dual`` from its topic and publishes a fresh one (built and
serialized like a node's, the size of a unicycle iteration's) on the next member's topic, so one
round is three hops of what an ADMM iteration does three times, minus the layer arithmetic.

``python -m lca_ros.experiments.ring ROLE ROUNDS [TRANSPORT]`` runs one member; :func:`ring_hop_ms`
starts all three and returns the median time per hop.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from ..graph.env import ros_environment
from ..graph.node import RosNode
from ..graph.qos import QOS_PROTOCOL
from ..nodes import protocol as c

__all__ = ["ring_hop_ms"]

TOPICS = ("/lca_bench/ring/a", "/lca_bench/ring/b", "/lca_bench/ring/c")


def _member(role: int, rounds: int, timeout: float = 60.0) -> None:
    node = RosNode(f"/lca_bench/ring{role}")
    pub = node.create_publisher(c.Dual, TOPICS[(role + 1) % 3], QOS_PROTOCOL)
    v = np.zeros((21, 3))
    arrivals: list[float] = []
    token: list[int] = []  # member 0: the probe that made it round first; the others relay all

    def on_message(msg) -> None:
        if role == 0:
            if not token:
                token.append(int(msg.solve_id))
            if msg.solve_id != token[0]:
                return  # a later probe: dropped, one message circulates
            arrivals.append(time.monotonic())
            if len(arrivals) > rounds:
                node.shutdown()
                return
        pub.publish(c.dual_msg(msg.solve_id, msg.iteration + 1, v, None, 1.0))

    sub = node.create_subscription(c.Dual, TOPICS[role], on_message, QOS_PROTOCOL)
    deadline = time.monotonic() + timeout
    while not (pub.get_subscription_count() >= 1 and sub.get_publisher_count() >= 1):
        node.spin_once(0.01)
        if time.monotonic() > deadline:
            raise SystemExit(f"ring member {role}: neighbours not found within {timeout:g} s")
    probe, next_probe = 0, 0.0
    while not node.is_shutdown and time.monotonic() < deadline:
        # member 0 sends a new probe every 0.25 s until one comes back: a member whose own writer
        # was not matched yet when a message reached it cannot lose the ring's only message
        if role == 0 and not token and time.monotonic() >= next_probe:
            probe += 1
            next_probe = time.monotonic() + 0.25
            pub.publish(c.dual_msg(probe, 0, v, None, 1.0))
        node.spin_once(0.05)
    if role == 0:
        rounds_s = np.diff(arrivals[5:])  # the first rounds warm the caches up
        print(json.dumps({"rounds": len(rounds_s), "round_ms": 1e3 * float(np.median(rounds_s))}), flush=True)


def ring_hop_ms(rounds: int = 500, timeout: float = 60.0, executor: str = "events") -> float:
    """Median milliseconds per hop around a three-process ring (see the module docstring); ``executor``
    ``events`` (rclpy's C++ EventsExecutor, the nodes' default) or ``single`` (SingleThreadedExecutor)."""

    cmd = [sys.executable, "-m", "lca_ros.experiments.ring"]
    env = dict(ros_environment(), LCA_ROS_RCLPY_EXECUTOR=executor)
    others = [subprocess.Popen([*cmd, str(r), str(rounds)], stdout=subprocess.DEVNULL, env=env)
              for r in (1, 2)]
    try:
        out = subprocess.run([*cmd, "0", str(rounds)], capture_output=True, text=True,
                             timeout=timeout + 10, env=env)
        if out.returncode != 0:
            raise RuntimeError(f"ring member 0 failed: {out.stderr.strip()[-500:]}")
        return json.loads(out.stdout.strip().splitlines()[-1])["round_ms"] / 3.0
    finally:
        for p in others:
            p.terminate()
        for p in others:
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


if __name__ == "__main__":
    _member(int(sys.argv[1]), int(sys.argv[2]))
