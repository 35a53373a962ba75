"""What every node process shares: a clean stop on SIGTERM/SIGINT, the spin loop, its liveliness
(and its watch of the other nodes') and its readiness announcement."""

from __future__ import annotations

import os
import signal

from ..graph.auth import TAG_SEP
from ..graph.liveliness import Alive, Watch, watched_by, writers
from ..graph.ratelog import RateLimitedLog
from ..graph.topics import alive_topic, awaited, full_name

__all__ = ["StopFlag", "announce_ready", "ignore_late_interrupts", "install_shutdown", "parse_ready", "ready_checks",
           "role_nodes", "spin_until", "start_liveness"]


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


def role_nodes(rclpy_node, role: str, namespace: str) -> set[str]:
    """The full names of the nodes that write the liveliness topic of ``role`` in ``namespace``: the
    graph's node of that role (each node writes its own, :func:`start_liveness`), whatever its
    name; a ``topic echo``, the recorder or the Foxglove bridge writes none."""
    return set(writers(rclpy_node, alive_topic(role).full(namespace)).values())


def ready_checks(node, role: str, entities: dict) -> list:
    """Node ``role``'s readiness, from the topic table (:func:`lca_ros.graph.topics.awaited`): for
    each topic it writes, a reader of each graph role that reads it is on the graph (a node of that
    role by :func:`role_nodes`) and the writer has matched at least that many readers; for each
    topic it reads, a writer has matched. ``entities``: the node's publisher or subscription of
    each such topic, by its table key; ``None`` for a topic the node has none of in its mode (the
    plant reads ``dual`` only while serving), which is then not awaited. A key missing altogether is
    a programming error (KeyError)."""
    checks = []
    for topic, side, roles in awaited(role):
        entity = entities[topic.name]
        if entity is None:
            continue
        if side == "writers":
            checks.append(lambda e=entity: e.get_publisher_count() >= 1)
            continue

        def readers(e=entity, name=topic.name, roles=roles) -> bool:
            g = node.rclpy_node
            there = {full_name(i.node_name, i.node_namespace)
                     for i in g.get_subscriptions_info_by_topic(g.resolve_topic_name(name))}
            return e.get_subscription_count() >= len(roles) and \
                all(there & role_nodes(g, r, node.namespace) for r in roles)

        checks.append(readers)
    return checks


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
