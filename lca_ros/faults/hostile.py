"""Hostile samples a foreign participant sends on the topics the nodes read (issue 8, item 5).

:func:`hostile_batches` builds, for one kind of hostility, ``count`` messages per topic: a list
of ``(topic, message class, qos, payload)`` where ``payload`` is a message object or raw CDR bytes
(``Publisher.publish`` sends bytes as they are: the way to put another layout, truncated or
oversized data under the right type name). :class:`Injector` publishes them from its own node.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from rclpy.serialization import serialize_message

from ..graph.node import RosNode
from ..graph.qos import QOS_LATCHED, QOS_PROTOCOL, QOS_READER
from ..graph.topics import TOPICS as GRAPH_TOPICS
from ..nodes import protocol as c

__all__ = ["KINDS", "READERS", "SERVING_READERS", "T", "TOPICS", "hostile_batches", "Injector"]

#: every topic of the graph by its table name, as its full name (in the default namespace)
T = {name: t.full() for name, t in GRAPH_TOPICS.items()}

#: kind -> what it sends (the report's row names)
KINDS = {
    "layout": "payloads of another layout under the right type name",
    "truncated": "truncated and oversized data",
    "length": "arrays of the wrong length",
    "nonfinite": "NaN and Inf values",
    "ids": "stale, future and duplicated solve_id / iteration",
    "goals": "goals non-finite, far away or outside the workspace",
    "goal_flood": "a flood of 10,000 goals in a second",
    "request_flood": "a flood of 10,000 solve requests in a second",
}

#: the topics the nodes read protocol data from, with the writer QoS a foreign publisher uses
TOPICS = {
    T["solve_request"]: (c.SolveRequest, QOS_PROTOCOL), T["reference"]: (c.Reference, QOS_PROTOCOL),
    T["trajectory"]: (c.Trajectory, QOS_PROTOCOL), T["dual"]: (c.Dual, QOS_PROTOCOL),
    T["solution/reference"]: (c.Reference, QOS_LATCHED), T["solution/trajectory"]: (c.Trajectory, QOS_LATCHED),
    T["goal"]: (c.PoseStamped, QOS_PROTOCOL), T["plant/summary"]: (c.String, QOS_LATCHED),
    T["plant/state"]: (c.PlantState, QOS_PROTOCOL),
}
#: the readers of each topic in ``lca-ros launch`` (the nodes and the launcher): the injector
#: sends once its writer has matched them all, so that every one of them gets the samples
READERS = {
    T["solve_request"]: 4, T["reference"]: 2, T["trajectory"]: 2, T["dual"]: 3,  # planner, tracker, dual, launcher
    T["solution/reference"]: 2, T["solution/trajectory"]: 2, T["goal"]: 1, T["plant/summary"]: 1, T["plant/state"]: 1,
}
#: The same for a serving graph: no launcher reads its topics, the plant reads every Dual.
SERVING_READERS = {**READERS, T["solve_request"]: 3, T["solution/reference"]: 1, T["solution/trajectory"]: 1,
                   T["plant/summary"]: 0, T["plant/state"]: 0}


def _pose(x: float, y: float):
    return c.PoseStamped(header=c.make_header(c.FRAME), pose=c.Pose(
        position=c.Point(x=float(x), y=float(y), z=0.0), orientation=c.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)))


def _valid(problem, topic: str, i: int):
    """A well-formed message for ``topic`` (solve 1, iteration ``i``), the base the kinds distort."""
    p = problem
    r = np.zeros((p.N + 1, p.q))
    a = np.zeros((p.N, p.m)) if p.has_input_reference else None
    if topic == T["solve_request"]:
        return c.request_msg(1, p.x0, p.m)
    if topic in (T["reference"], T["solution/reference"]):
        return c.reference_msg(1, i, r, a, 1.0)
    if topic == T["dual"]:
        return c.dual_msg(1, i, r, a, 1.0)
    if topic in (T["trajectory"], T["solution/trajectory"]):
        x = np.zeros((p.N + 1, p.n))
        return c.Trajectory(header=c.make_header(c.FRAME), solve_id=1, iteration=i, horizon=p.N, state_dim=p.n,
                            input_dim=p.m, x=c.to_field(x), u=c.to_field(np.zeros((p.N, p.m))), tracker_iterations=1,
                            gain_type="ilqr", k_fb=c.to_field(np.zeros((p.N, p.m, p.n))), ff_dim=0, k_ff=[], nu=[])
    if topic == T["goal"]:
        return _pose(*np.asarray(p.goal, dtype=float)[:2])
    if topic == T["plant/summary"]:
        return c.String(data='{"steps": 1}')
    return c.PlantState(header=c.make_header(c.FRAME), step=i, solve_id=1, time=0.0, state_dim=p.n, input_dim=p.m,
                        x=c.to_field(np.zeros(p.n)), u=c.to_field(np.zeros(p.m)), tracking_error=0.0,
                        constraint_violated=False)


def _distort(kind: str, problem, topic: str, i: int, rng):
    """One hostile payload of ``kind`` for ``topic`` (a message, raw bytes, or None: not for this topic)."""

    base = _valid(problem, topic, i)
    if kind == "layout":  # another type's bytes under this type name
        other = c.String(data="x" * int(rng.integers(0, 64))) if topic != T["plant/summary"] else _pose(1.0, 2.0)
        return serialize_message(other)
    if kind == "truncated":  # cut short; or arrays far longer than declared (64 KiB)
        raw = serialize_message(base)
        if i % 2:
            return raw[: int(rng.integers(4, max(5, len(raw) - 1)))]
        for field in ("x0", "r", "x", "v"):
            if hasattr(base, field):
                setattr(base, field, c.to_field(np.zeros(8192)))
                return base
        return raw + bytes(65_536) if topic != T["plant/summary"] else c.String(data="x" * 1_000_001)
    if kind == "length":
        for field in ("x0", "r", "x", "v", "poses", "data"):
            if hasattr(base, field) and field not in ("data", "poses"):
                setattr(base, field, list(getattr(base, field))[:-1])
                return base
        return None if topic != T["plant/summary"] else c.String(data="[" * 100_000)
    if kind == "nonfinite":
        bad = [np.nan, np.inf, -np.inf][i % 3]
        if topic == T["goal"]:
            return _pose(bad, bad)
        if topic == T["plant/summary"]:
            return c.String(data='{"terminal_error": NaN, "steps": Infinity}')
        for field in ("x0", "r", "x", "v"):
            if hasattr(base, field):
                vals = np.asarray(getattr(base, field), dtype=float)
                vals[int(rng.integers(0, vals.size))] = bad
                setattr(base, field, c.to_field(vals))
        if hasattr(base, "rho"):
            base.rho = bad
        return base
    if kind == "ids":
        if not hasattr(base, "solve_id"):
            return None
        # stale, future, far-future ids; of solve 1 future iterations (a message of solve 1 at an
        # iteration under way would be a well-formed message of the current solve: not refusable)
        base.solve_id = [0, 2**32, 2**64 - 2, 1][i % 4]
        if hasattr(base, "iteration"):
            base.iteration = [0, 1, 10**6 + i, 2**31 - 1][(i // 4) % 4] if base.solve_id != 1 else 10**6 + i
        elif topic == T["solve_request"] and base.solve_id == 1:
            pass  # a duplicate of the graph's first request
        return base
    if kind == "goals":
        if topic != T["goal"]:
            return None
        return _pose(*[(np.nan, np.nan), (1e6, -1e6), (np.inf, 0.0), (-1e4, 3.0)][i % 4])
    if kind == "goal_flood":
        return None if topic != T["goal"] else _pose(2.0 + (i % 7) * 0.1, 2.5)
    if kind == "request_flood":
        if topic != T["solve_request"]:
            return None
        base.solve_id = int(rng.integers(2, 2**63))
        base.x0 = c.to_field(np.asarray(problem.x0, dtype=float) + rng.normal(0, 0.5, problem.n))
        return base
    raise ValueError(f"unknown hostile kind {kind!r}; expected one of {list(KINDS)}")


def hostile_batches(kind: str, problem, count: int = 1000, seed: int = 0) -> list[tuple]:
    """``count`` hostile payloads of ``kind`` per topic it applies to: ``[(topic, type, qos, payload)]``.
    The floods send 10,000 on their topic."""
    rng = np.random.default_rng(seed)
    n = 10_000 if kind.endswith("_flood") else count
    out = []
    for topic, (typ, qos) in TOPICS.items():
        for i in range(n):
            payload = _distort(kind, problem, topic, i, rng)
            if payload is None:
                break
            out.append((topic, typ, qos, payload))
    return out


class Injector:
    """A foreign participant (its own node, this process, a thread): once each of its publishers
    has matched the topic's ``readers`` (default :data:`READERS`) and the graph's first
    SolveRequest is seen, it publishes ``batches`` as fast as it can (the floods within about a
    second) and records when it began and ended."""

    def __init__(self, batches: list[tuple], node_name: str = "/lca_foreign/injector",
                 readers: dict[str, int] | None = None) -> None:
        self.batches, self.node_name = batches, node_name
        self.readers = dict(READERS if readers is None else readers)
        self.stop, self.done = threading.Event(), threading.Event()
        self.sent = 0
        self.started_at = self.ended_at = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> "Injector":
        self.thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop.set()
        self.thread.join(timeout=30)

    def _run(self) -> None:
        node = RosNode(self.node_name)
        try:
            pubs = {}
            for topic, typ, qos, _ in self.batches:
                if topic not in pubs:
                    pubs[topic] = node.create_publisher(typ, topic, qos)
            seen = threading.Event()
            node.create_subscription(c.SolveRequest, T["solve_request"], lambda m: seen.set(), QOS_READER)
            # (its own request reader is matched too)
            need = {t: self.readers.get(t, 1) + (t == T["solve_request"]) for t in pubs}
            while not self.stop.is_set() and not (seen.is_set() and all(
                    p.get_subscription_count() >= need[t] for t, p in pubs.items())):
                node.spin_once(0.02)
            self.started_at = time.monotonic()
            for topic, _, _, payload in self.batches:
                if self.stop.is_set():
                    break
                pubs[topic].publish(payload)
                self.sent += 1
            self.ended_at = time.monotonic()
            self.done.set()
            while not self.stop.is_set():  # keep the participant (and its reliable history) alive
                node.spin_once(0.05)
        finally:
            node.shutdown()
