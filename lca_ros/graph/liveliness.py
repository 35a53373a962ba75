"""Liveness: DDS liveliness as the fast trigger, a node's own signed signs of life as the evidence.

Each node of the graph owns a liveliness topic (``alive/<role>``, :func:`.topics.alive_topic`)
and one writer on it, :class:`Alive`: MANUAL_BY_TOPIC with a lease of ``lease_s`` (the graph's
``node_timeout``), written by a timer of the node's own executor, so a node that is stopped
(SIGSTOP) or stuck in a callback falls silent and its lease runs out. (AUTOMATIC liveliness is
asserted by a Fast DDS thread, which runs on while Python is stuck.) Each write is a sign of
life, a ``std_msgs/String`` ``"ROLE EPOCH SEQ GID"``: a random epoch of the process, a sequence
number counting up, and the GID of the node's own alive writer (read off the graph right after
the writer was made); under the graph's message key it is signed (HMAC over the topic's full
name, :mod:`.auth`), so no one else can write one, and a replayed one (its number not above
the last) counts for nothing.

:class:`Watch` reads the liveliness topics of the nodes it watches, with MANUAL_BY_TOPIC readers
of the same lease (Fast DDS tracks a writer's liveliness only for a reader with a finite lease,
and by the reader's kind). The liveliness events carry counts, not writer identities, so
anyone's writer on a node's topic changes them. With a key, an event is only the trigger: a
not-alive change makes the node suspect, and it is **lost** (confirmed) only once its own
signed signs of life have also stopped for a lease; its own writer's GID (from those signs)
gone from the graph is a loss at once (its process exited), whatever foreign writers remain; a
node said to be up (:meth:`Watch.expect`) that sends no sign of life within a lease never
became alive. A foreign writer on the topic (a GID not the node's) is logged once and changes
nothing. Without a key nothing tells the node's writer from another's: any not-alive change is
the node's loss, as it always was (said once: unauthenticated); a left writer and the
expectation go by the GID the node's (unsigned, so forgeable) signs name.

Who watches whom: :func:`watched_by`. The launcher watches every node and names a lost one;
each node watches the other three and logs a loss, and the plant without a launcher (``ros2
launch``, ``lca-ros run``) ends its run on the loss of a layer node (:mod:`lca_ros.nodes.plant`).
:meth:`Watch.confirmed` and :meth:`Watch.status` answer "lost?" without a graph query (for a
caller's diagnostics).
"""

from __future__ import annotations

import secrets
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from rclpy.event_handler import SubscriptionEventCallbacks

from .msgs import message_class
from .qos import to_rclpy
from .topics import LAUNCHER, NODES, alive_topic, full_name, node_name

__all__ = ["ASSERT_PERIOD_S", "Alive", "Watch", "assert_period", "gid_text", "watched_by", "writers"]

#: The longest time between two assertions of a node's liveliness (shorter for a short lease).
ASSERT_PERIOD_S = 0.25
#: Seconds between two looks at a watched topic's writers (their GIDs) when no event asks for one.
SCAN_PERIOD_S = 0.5


def assert_period(lease_s: float) -> float:
    """Seconds between a node's assertions: at most :data:`ASSERT_PERIOD_S`, 8 within a lease."""
    return min(ASSERT_PERIOD_S, lease_s / 8.0)


def watched_by(role: str) -> tuple[str, ...]:
    """The roles whose liveliness ``role`` watches: the launcher every node, a node the others."""
    return NODES if role == LAUNCHER else tuple(r for r in NODES if r != role)


def gid_text(gid) -> str:
    """An endpoint GID (bytes or a list of ints) as dotted hex, as ``ros2 topic info -v`` shows it."""
    return ".".join(f"{int(b):02x}" for b in gid)


def writers(rclpy_node, topic: str) -> dict[str, str]:
    """``{GID: the writer's node's full name}`` of the writers on ``topic`` (a full name) as
    ``rclpy_node`` sees the graph."""
    return {gid_text(i.endpoint_gid): full_name(i.node_name, i.node_namespace)
            for i in rclpy_node.get_publishers_info_by_topic(topic)}


class Alive:
    """Node ``role``'s liveliness writer on ``node`` (a :class:`~.node.RosNode`), written every
    :func:`assert_period` from the node's executor with a sign of life (module docstring),
    signed under the node's message key if it has one; its lease is ``lease_s``. ``gid``: the
    writer's GID, read right after it was made; ``epoch``: this process's."""

    def __init__(self, node, role: str, lease_s: float) -> None:
        topic = alive_topic(role)
        self.role, self.lease_s = role, float(lease_s)
        rn = node.rclpy_node
        self.topic = rn.resolve_topic_name(topic.name)
        self.msg_type = message_class(topic.type)
        before = set(writers(rn, self.topic))
        self.pub = rn.create_publisher(self.msg_type, topic.name, to_rclpy(topic.writer, self.lease_s))
        own = full_name(rn.get_name(), rn.get_namespace())
        mine = [g for g, n in writers(rn, self.topic).items() if g not in before and n == own]
        self.gid = mine[0] if len(mine) == 1 else None  # (None: not told apart; its signs say "-")
        self.epoch = secrets.token_hex(8)
        self.seq = 0
        self.auth = getattr(node, "authenticator", None)
        self.hooks: list[Callable[[], None]] = []  # more work for the same timer (a node's own Watch)
        self.timer = node.create_timer(assert_period(self.lease_s), self._tick)

    def sign_of_life(self):
        """The next sign of life (signed where there is a key)."""
        self.seq += 1
        msg = self.msg_type(data=f"{self.role} {self.epoch} {self.seq} {self.gid or '-'}")
        return self.auth.sign(msg, self.topic) if self.auth is not None else msg

    def _tick(self) -> None:
        self.pub.publish(self.sign_of_life())  # a write asserts a MANUAL_BY_TOPIC writer's liveliness
        for hook in self.hooks:
            hook()


def parse_sign(text: str) -> tuple[str, str, int, str] | None:
    """``"ROLE EPOCH SEQ GID"`` -> ``(role, epoch, seq, gid)``; None for anything else."""
    parts = str(text).split(" ")
    if len(parts) != 4 or not parts[2].isdigit():
        return None
    return parts[0], parts[1], int(parts[2]), parts[3]


@dataclass
class _Watched:
    """What a :class:`Watch` knows of one node."""

    name: str
    role: str
    topic: str
    gid: str | None = None  # its own alive writer's (from its signs of life)
    epoch: str | None = None
    seq: int = 0
    evidence: float | None = None  # time.monotonic() of its latest own sign of life
    suspect: float | None = None  # a not-alive change since that sign
    present: bool = False  # its GID was seen among the topic's writers
    foreign: set = field(default_factory=set)  # the foreign GIDs logged
    refused: int = 0  # signs refused (not signed, replayed, another epoch)


class Watch:
    """The liveliness of nodes ``roles`` as ``node`` sees it (see the module docstring).

    ``lost``: ``{full node name: time.monotonic() of its loss}`` while lost (``why``: what was
    seen); ``seen``: the nodes once alive (their own sign of life arrived); ``on_change(name,
    lost, why)`` (optional) is called on each loss and return. :meth:`poll` does the timed part
    (the owner calls it often: the launcher each spin, a node from its assertion timer)."""

    def __init__(self, node, roles, lease_s: float,
                 on_change: Callable[[str, bool, str], None] | None = None) -> None:
        self.node = node
        self.lease_s = float(lease_s)
        self.period = assert_period(self.lease_s)
        self.on_change = on_change
        self.auth = getattr(node, "authenticator", None)
        self.lost: dict[str, float] = {}
        self.why: dict[str, str] = {}
        self.kind: dict[str, str] = {}  # of each loss: "lease", "exited" or "never"
        self.seen: set[str] = set()
        self.expected: dict[str, float] = {}  # nodes said to be up, without a sign of life yet: since when
        self.names = {role: node_name(role, node.namespace) for role in roles}
        self.nodes: dict[str, _Watched] = {}
        self.subs = []
        self._scan_at = 0.0  # when the writers are looked at next
        self._polled = self._awake = time.monotonic()
        self._said_unauthenticated = False
        rn = node.rclpy_node
        for role, name in self.names.items():
            topic = alive_topic(role)
            st = self.nodes[name] = _Watched(name, role, rn.resolve_topic_name(topic.name))
            events = SubscriptionEventCallbacks(liveliness=lambda info, st=st: self._changed(st, info))
            self.subs.append(rn.create_subscription(
                message_class(topic.type), topic.name, lambda msg, st=st: self._sign(st, msg),
                to_rclpy(topic.reader, self.lease_s), event_callbacks=events))

    # ---- what a caller asks ------------------------------------------------------------------
    def confirmed(self, name: str) -> bool:
        """Whether node ``name`` is lost now (a confirmed loss; no graph query)."""
        return name in self.lost

    def status(self, name: str) -> tuple[str, str]:
        """``(level, text)`` of node ``name``: ``lost`` (why), ``suspect`` (a not-alive change
        not confirmed), ``alive``, ``expected`` (said up, no sign of life yet) or ``unseen``."""
        st = self.nodes[name]
        if name in self.lost:
            return "lost", self.why[name]
        if st.suspect is not None and name in self.seen:
            return "suspect", (f"a liveliness lapse on {st.topic} {time.monotonic() - st.suspect:.1f} s ago; "
                               "not confirmed (its signed signs of life go on)")
        if name in self.seen:
            return "alive", "its own signs of life arrive" + ("" if self.auth else " (unauthenticated)")
        if name in self.expected:
            return "expected", "said to be up; no sign of life of it yet"
        return "unseen", "no sign of life of it yet"

    def first_lost(self) -> str | None:
        """The node lost longest ago (None: none is lost now)."""
        self.poll()
        return min(self.lost, key=self.lost.get) if self.lost else None

    def expect(self, name: str) -> None:
        """Node ``name`` is up (it said it is ready, or it sent the graph's first request): if no
        sign of life of its own (signed, or without a key naming its own writer) reaches this watch
        within a lease from now, it counts as lost (it never became alive). A node stopped before
        its first sign reached the watch would otherwise never be named; anyone's liveliness
        assertions on its topic do not meet the expectation."""
        if name in self.nodes and name not in self.seen:
            self.expected.setdefault(name, time.monotonic())

    def check_expected(self) -> None:  # (the name a node's assertion timer knows it by)
        self.poll()

    # ---- events and samples ------------------------------------------------------------------
    def _changed(self, st: _Watched, info) -> None:
        """One liveliness-changed event (counts) of node ``st``'s topic: the trigger."""
        self._scan_at = 0.0  # a writer came, lapsed or left: look at the writers now
        if info.not_alive_count_change > 0:
            if self.auth is None:
                self._unauthenticated()
                self._lose(st.name, "lease", f"its liveliness lease ({self.lease_s:g} s) ran out: stopped or stuck "
                           "(unauthenticated: without a message key a foreign writer's lapse looks the same)")
            else:
                st.suspect = st.suspect or time.monotonic()
                self._confirm(st, time.monotonic())
        elif self.auth is None and info.not_alive_count == 0 and info.alive_count > 0 \
                and self.kind.get(st.name) == "lease" and st.name in self.lost:
            self._back(st.name)  # (as it always was without a key: no writer on its topic is not alive)

    def _sign(self, st: _Watched, msg) -> None:
        """A sample on node ``st``'s topic: its own sign of life, or nothing."""
        if self.auth is not None:
            if self.auth.check(msg, st.topic) is not None:
                st.refused += 1  # anyone's: not signed under the graph's key
                return
        sign = parse_sign(msg.data)
        if sign is None or sign[0] != st.role:
            st.refused += 1
            return
        _, epoch, seq, gid = sign
        if self.auth is None:  # unsigned: the node's own if it names a writer on the topic (not just an assertion)
            if st.gid is None:
                if gid not in writers(self.node.rclpy_node, st.topic):
                    return
                st.gid, st.present = gid, True
            if gid != st.gid:
                return
            self._alive(st)
            return
        if st.epoch is not None and epoch != st.epoch:
            # another process of the node's (restarted) only once the old one's writer is gone
            if st.gid is not None and st.gid in writers(self.node.rclpy_node, st.topic):
                st.refused += 1
                return
            st.seq, st.present = 0, False
        elif seq <= st.seq:
            st.refused += 1  # a replay
            return
        st.epoch, st.seq, st.gid = epoch, seq, (gid if gid != "-" else None)
        st.evidence, st.suspect = time.monotonic(), None
        self._alive(st)

    def _alive(self, st: _Watched) -> None:
        self.seen.add(st.name)
        self.expected.pop(st.name, None)
        # back: with a key on its next signed sign; without one only from "never alive" (a lapse is
        # undone by the counts, _changed, as it always was)
        if st.name in self.lost and (self.auth is not None or self.kind[st.name] == "never"):
            self._back(st.name)

    def _back(self, name: str) -> None:
        del self.lost[name]
        if self.on_change is not None:
            self.on_change(name, False, "alive again")

    def _lose(self, name: str, kind: str, why: str) -> None:
        if name in self.lost:
            return
        self.lost[name], self.why[name], self.kind[name] = time.monotonic(), why, kind
        if self.on_change is not None:
            self.on_change(name, True, why)

    def _unauthenticated(self) -> None:
        if not self._said_unauthenticated:
            self._said_unauthenticated = True
            self.node.get_logger().warn("no message key: a liveliness lapse is taken for a node's loss unconfirmed "
                                        "(unauthenticated: a foreign writer on its topic could raise it)")

    # ---- the timed part ----------------------------------------------------------------------
    def poll(self) -> None:
        """Confirm the losses: a suspect node without a sign of life for a lease, an expected one
        without any, a node whose own writer left the graph; log foreign writers once."""
        now = time.monotonic()
        if now - self._polled > max(1.0, 4 * self.period):
            self._awake = now  # this watch itself was held up: the signs queued meanwhile come first
        self._polled = now
        if now >= self._scan_at:
            self._scan_at = now + SCAN_PERIOD_S
            for st in self.nodes.values():
                self._scan(st)
        for st in self.nodes.values():
            if st.name in self.lost:
                continue
            self._confirm(st, now)
            since = self.expected.get(st.name)
            if since is not None and now - since > self.lease_s and now - self._awake >= 2 * self.period:
                del self.expected[st.name]
                self._lose(st.name, "never", f"it never became alive: no sign of life of its own "
                           f"{'(signed) ' if self.auth else '(unauthenticated) '}arrived within "
                           f"{self.lease_s:g} s after it was up: stopped or stuck")

    def _confirm(self, st: _Watched, now: float) -> None:
        """A suspect node (a not-alive change on its topic) is lost once its own latest signed sign
        of life is a lease old, less an assertion period: the lapse was then its own writer's (a
        running node's latest sign is about a period old)."""
        if now - self._polled > 2 * self.period or now - self._awake < 2 * self.period:
            return  # this watch was held up (stopped, or stuck in a callback): the signs queued meanwhile first
        if self.auth is not None and st.suspect is not None and st.evidence is not None \
                and now - st.evidence >= self.lease_s - self.period:
            self._lose(st.name, "lease", f"its liveliness lease ({self.lease_s:g} s) ran out and no signed sign "
                       f"of life came for {now - st.evidence:.1f} s: stopped or stuck")

    def _scan(self, st: _Watched) -> None:
        """Node ``st``'s topic's writers: its own writer gone is a loss; a foreign one is logged once."""
        found = writers(self.node.rclpy_node, st.topic)
        if st.gid is not None and st.gid in found:
            st.present = True
        elif st.gid is not None and st.present:
            self._lose(st.name, "exited", "its process exited: its liveliness writer left the graph")
        if st.gid is None:
            return
        for gid, owner in found.items():
            if gid != st.gid and gid not in st.foreign:
                st.foreign.add(gid)
                effect = ("changes nothing (its liveliness is not the node's)" if self.auth is not None else
                          "unauthenticated: its lapse would count as the node's loss")
                self.node.get_logger().warn(f"a foreign writer on {st.topic} (GID {gid}, node {owner}): not "
                                            f"{st.name}'s own; {effect}")
