"""Child process for the graph tests: ``python graph_proc.py <role> [args]``.

Roles
-----
talker SECONDS
    Node ``/lca/talker``: publishes lca_msgs/Reference on /lca/reference and
    std_msgs/String on /chatter at 20 Hz for SECONDS.
listener COUNT SECONDS
    Node ``/lca/listener``: prints ``got <data>`` for each /chatter String, exits after
    COUNT messages (or SECONDS).
echo SECONDS
    Node ``/lca/echo``: republishes every /ping Reference on /pong.
"""

from __future__ import annotations

import signal
import sys

from lca_ros.graph import DDSNode, Reference, String, make_header


def _stop_on_sigterm(node: DDSNode) -> None:
    """SIGTERM (test teardown) ends spin() cleanly, so the participant leaves the graph."""
    signal.signal(signal.SIGTERM, lambda *_: node.shutdown())


def talker(seconds: float) -> None:
    node = DDSNode("/lca/talker")
    ref = node.create_publisher(Reference, "/lca/reference")
    chat = node.create_publisher(String, "/chatter")
    count = [0]

    def tick() -> None:
        count[0] += 1
        ref.publish(Reference(header=make_header("map"), solve_id=7, iteration=count[0],
                              horizon=1, ref_dim=2, r=[1.0, 2.0, 3.0, 4.5], rho=0.5))
        chat.publish(String(data=f"hello {count[0]}"))

    node.create_timer(0.05, tick)
    node.create_timer(seconds, node.shutdown)
    _stop_on_sigterm(node)
    print("ready", flush=True)
    node.spin()


def listener(count: int, seconds: float) -> None:
    node = DDSNode("/lca/listener")
    got = [0]

    def on_msg(msg) -> None:
        print(f"got {msg.data}", flush=True)
        got[0] += 1
        if got[0] >= count:
            node.shutdown()

    node.create_subscription(String, "/chatter", on_msg)
    node.create_timer(seconds, node.shutdown)
    _stop_on_sigterm(node)
    print("ready", flush=True)
    node.spin()


def echo(seconds: float) -> None:
    node = DDSNode("/lca/echo")
    pong = node.create_publisher(Reference, "/pong")
    node.create_subscription(Reference, "/ping", pong.publish)
    node.create_timer(seconds, node.shutdown)
    _stop_on_sigterm(node)
    print("ready", flush=True)
    node.spin()


if __name__ == "__main__":
    role, args = sys.argv[1], sys.argv[2:]
    if role == "talker":
        talker(float(args[0]))
    elif role == "listener":
        listener(int(args[0]), float(args[1]))
    elif role == "echo":
        echo(float(args[0]))
    else:
        raise SystemExit(f"unknown role {role!r}")
