"""What every node process shares: a clean stop on SIGTERM/SIGINT, the spin loop, its liveliness
(and its watch of the other nodes') and its readiness announcement."""

from __future__ import annotations

import os
import signal

from ..graph.auth import TAG_SEP
from ..graph.liveliness import Alive, Watch, watched_by
from ..graph.ratelog import RateLimitedLog

__all__ = ["StopFlag", "announce_ready", "ignore_late_interrupts", "install_shutdown", "parse_ready", "spin_until",
           "start_liveness"]


class StopFlag:
    """Set by SIGTERM/SIGINT (or the launcher's disappearance); the spin loop checks it, so
    entities are never deleted in the middle of a callback."""

    def __init__(self) -> None:
        self.stop = False

    def set(self, *_) -> None:
        self.stop = True


def install_shutdown(node, watch_parent: bool = False) -> StopFlag:
    """SIGTERM/SIGINT end the spin loop cleanly; optionally also the launcher's disappearance."""
    flag = StopFlag()
    signal.signal(signal.SIGTERM, flag.set)
    signal.signal(signal.SIGINT, flag.set)
    if watch_parent:
        parent = os.getppid()

        def check():
            if os.getppid() != parent:
                node.get_logger().warn("launcher gone: shutting down")
                flag.set()

        node.create_timer(0.5, check)
    return flag


def ignore_late_interrupts() -> None:
    """The node is gone; what is left is the interpreter's teardown (JAX's takes a while), which
    Python runs with SIGINT's default action back: a second SIGINT then kills the process (exit
    -2). ``ros2 launch`` sends one after the terminal's Ctrl-C has reached the whole group, so from
    here on SIGINT is ignored (SIGTERM keeps its default: launch's escalation still ends a stuck exit)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def spin_until(node, flag: StopFlag, period: float = 0.1) -> None:
    while not flag.stop and not node.is_shutdown:
        node.spin_once(period)


def start_liveness(node, role: str, lease_s: float, on_change=None) -> Watch:
    """Node ``role``'s DDS liveliness (:class:`~lca_ros.graph.liveliness.Alive`, its signs of life
    written from its own spin loop, lease ``lease_s``: a node stopped or stuck in a callback falls
    silent) and its watch of the other nodes: a line on each confirmed loss and return (rate
    limited), then ``on_change(name, lost, why)``."""
    alive = Alive(node, role, lease_s)
    log = RateLimitedLog(node.get_logger(), period=lease_s)

    def changed(name: str, lost: bool, why: str) -> None:
        log.warn(name, "lost" if lost else "back", line=f"node {name} {'lost: ' if lost else ''}{why}")
        if on_change is not None:
            on_change(name, lost, why)

    watch = Watch(node, watched_by(role), lease_s, changed)
    # on the assertion timer: a second 0.25 s timer for it stalled the four `lca-ros run` graph at ADMM
    # iteration 0 (rclpy 7.1.6's EventsExecutor; the cause was not pinned down, a timer less avoids it)
    alive.hooks.append(watch.poll)
    watch.alive = alive  # (the node's own writer: its GID and epoch)
    return watch


def announce_ready(node, pub_ready, checks, role: str, period: float = 0.05, log: bool = True) -> None:
    """Once every ``check()`` holds, log and publish ``String("ROLE NAME")`` on the latched topic
    ``ready``: the node's role (``dual``) and its full name, whatever ``__node`` remap it has, so
    the graph's nodes find each other by role within their namespace. With a message key it is
    signed (its tag after the name, :mod:`lca_ros.graph.auth`): the launcher expects a node's
    signs of life from its authentic announcement only, so a forged one cannot name a node that is
    still starting lost."""
    timer = None

    def poll():
        if all(c() for c in checks):
            timer.cancel()
            msg = pub_ready.msg_type(data=f"{role} {node.full_name}")
            auth = getattr(node, "authenticator", None)
            pub_ready.publish(msg if auth is None else auth.sign(msg, pub_ready.topic_name))
            if log:
                node.get_logger().info("ready")

    timer = node.create_timer(period, poll)


def parse_ready(text: str) -> tuple[str, str] | None:
    """``"dual /lca/dual"`` (a signed one: its tag after the name) -> ``("dual", "/lca/dual")``;
    None for anything else on the topic."""
    text = str(text)
    if TAG_SEP in text:
        text = text.rpartition(TAG_SEP)[0]
    role, _, name = text.partition(" ")
    return (role, name) if role and name.startswith("/") and " " not in name else None
