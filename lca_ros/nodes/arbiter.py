"""The layer nodes' request policy, pure: which SolveRequest starts, waits, preempts or is refused,
and which protocol messages a node takes.

No middleware here (tested without DDS, ``tests/nodes/test_arbiter.py``); the planner, tracker and
dual nodes (:class:`~.solver.SolverNode`) ask :class:`RequestArbiter` and do what it answers, as the
plant's action server does with :class:`~.goals.GoalQueue`.

Ordering without knowing who published a request (rclpy gives a subscription no publisher gid):
solve ids are not compared, so no id, however large, makes a later one stale.

- **Own and foreign.** Whose a request is comes first (the graph's own: ``SolveRequest.graph_id``
  equal to the node's ``graph_id`` parameter; every request, for a node without one), before any
  other rule. The graph's and foreign requests have their ids apart (:attr:`RequestArbiter.seen`,
  :attr:`RequestArbiter.seen_foreign`, each the last :data:`SEEN_IDS`), so a foreign request never
  burns an id of the graph's.
- **Ids ahead.** A foreign id within :data:`OWN_IDS_AHEAD` of the graph's latest is refused (the
  graph's plant counts its ids up by one; the protocol messages carry the id alone).
- **Seen ids.** A request whose id was seen already (among its kind) is a duplicate or a replay:
  refused.
- **One solve at a time; coalescing.** A request that comes while a solve runs waits and starts
  when it ends; the latest waiting request wins (a flood is coalesced into one).
- **Preemption.** The graph's own requests come first: one preempts a solve of a foreign request at
  once, and a foreign request neither displaces a waiting own one nor abandons an own solve.
- **Stalled solves.** A solve without progress for :data:`ABANDON_AFTER_S` while a request waits
  is abandoned for it (:meth:`RequestArbiter.abandon`).
- **Cancel.** A ``cancel`` request (the graph's own only) ends the solve of its id, or drops it
  from waiting.
- **Serving.** While the node is not serving (a managed node that is inactive) every request is
  refused.
- **The iteration window.** Protocol messages are taken only for the solve in progress within its
  window (:data:`ITERATION_WINDOW`), or as early messages of a solve not yet requested (or the
  waiting one), for the first iterations only (:meth:`RequestArbiter.window`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["ABANDON_AFTER_S", "ITERATION_WINDOW", "OWN_IDS_AHEAD", "SEEN_IDS", "Decision", "Request",
           "RequestArbiter", "Running"]

#: A layer node takes iteration ``k`` of the solve it works on only for ``k`` in
#: ``[s.k - 1, s.k + ITERATION_WINDOW]`` (the ring never runs further ahead); an early message of a
#: solve whose request has not arrived yet only for ``k <= ITERATION_WINDOW``.
ITERATION_WINDOW = 2
#: A solve with no new iteration for this long is abandoned when another request waits for it.
ABANDON_AFTER_S = 5.0
SEEN_IDS = 4096  # request ids remembered (the graph's and foreign ones apart), to refuse duplicates and replays
#: With a graph id, the solve ids up to this many beyond the graph's latest are the graph's (its
#: plant counts them up by one): a foreign request there could collide with a solve of the graph's
#: own (its protocol messages carry the id alone), so it is refused.
OWN_IDS_AHEAD = 2**20


@dataclass(frozen=True)
class Request:
    """A SolveRequest as the policy sees it: its id, its ``graph_id`` (0: none), whether it is a
    cancel, and what the node starts from it later (``payload``: the message)."""

    solve_id: int
    graph_id: int = 0
    cancel: bool = False
    payload: Any = None


@dataclass(frozen=True)
class Running:
    """The solve a node is working on: its id, whether it is the graph's own, the node's next
    iteration ``k`` and the time (monotonic, s) of its last new iteration."""

    solve_id: int
    own: bool
    k: int = 0
    progress_at: float = 0.0


@dataclass(frozen=True)
class Decision:
    """What the node does with a request: ``start`` it now, let it ``wait``, ``preempt`` the solve
    under way for it (end that solve; the request waits and starts next), ``reject`` it (with its
    ``reason``), ``cancel`` the solve under way, or nothing (``dropped``: a cancel that took a
    waiting request out; ``ignored``: a cancel of nothing)."""

    action: str
    reason: str | None = None


class RequestArbiter:
    """The request policy of one layer node (see the module docstring): :meth:`decide` per
    request, :meth:`take_waiting` when a solve ends, :meth:`abandon` on a timer, :meth:`window`
    per protocol message.

    Args:
      graph_id: the node's graph (0: none, every request is the graph's).
    """

    def __init__(self, graph_id: int = 0) -> None:
        self.graph_id = int(graph_id)
        self.waiting: Request | None = None  # the latest request that came while a solve was running
        self.seen: dict[int, None] = {}  # the graph's request ids seen, oldest first (bounded)
        self.seen_foreign: dict[int, None] = {}  # foreign request ids seen (bounded)
        self.own_latest = 0  # the graph's latest request id
        self.serving = True  # a managed node between activate and deactivate (always, unmanaged)

    def own(self, graph_id: int) -> bool:
        """Whether a request of ``graph_id`` is this node's graph's (every request is, without a graph_id)."""
        return self.graph_id == 0 or int(graph_id) == self.graph_id

    def refused(self, sid: int, own: bool) -> str | None:
        """Why a request of id ``sid`` (the graph's own or not) is refused before any ordering, or None."""
        if own:
            return "duplicate solve id" if sid in self.seen else None
        if self.graph_id and sid <= self.own_latest + OWN_IDS_AHEAD:
            return (f"not this graph's request, with an id the graph's own may take (up to "
                    f"{self.own_latest + OWN_IDS_AHEAD})")
        return "duplicate solve id (not this graph's request)" if sid in self.seen_foreign else None

    def was_requested(self, sid: int) -> bool:
        """Whether a request of id ``sid`` (the graph's or foreign) was seen."""
        return sid in self.seen or sid in self.seen_foreign

    def decide(self, req: Request, running: Running | None) -> Decision:
        """What to do with ``req`` while ``running`` (None: no solve under way); a request that
        is not refused is remembered (seen), and one told to wait or preempt is :attr:`waiting`."""
        sid, own = int(req.solve_id), self.own(req.graph_id)
        if req.cancel:
            return self._cancel(sid, own, running)
        if not self.serving:
            return Decision("reject", "inactive (a managed node that is not active)")
        why = self.refused(sid, own)
        if why is not None:
            return Decision("reject", why)
        seen = self.seen if own else self.seen_foreign
        seen[sid] = None
        while len(seen) > SEEN_IDS:
            del seen[next(iter(seen))]
        if own:
            self.own_latest = max(self.own_latest, sid)
        if running is None:
            return Decision("start")
        if own and not running.own:  # the graph's own request preempts a foreign solve at once
            self.waiting = req
            return Decision("preempt")
        if own or self.waiting is None or not self.own(self.waiting.graph_id):
            self.waiting = req  # the latest wins, but never a foreign request over an own one
            return Decision("wait")
        return Decision("reject", "not this graph's request, and one of its own waits")

    def _cancel(self, sid: int, own: bool, running: Running | None) -> Decision:
        if not own:
            return Decision("reject", "a cancel that is not this graph's")
        dropped = self.waiting is not None and int(self.waiting.solve_id) == sid
        if dropped:
            self.waiting = None
        if running is not None and running.solve_id == sid:
            return Decision("cancel")
        return Decision("dropped" if dropped else "ignored")

    def take_waiting(self) -> Request | None:
        """The request that starts now that a solve ended (None: none waits); it waits no more."""
        req, self.waiting = self.waiting, None
        return req

    def set_serving(self, serving: bool) -> None:
        """Serving or not; a node that stops serving forgets its waiting request."""
        self.serving = bool(serving)
        if not serving:
            self.waiting = None

    def abandon(self, running: Running | None, now: float) -> bool:
        """Whether ``running`` is abandoned for the waiting request: no progress for
        :data:`ABANDON_AFTER_S` (``now`` monotonic, s), and never an own solve for a foreign request."""
        w = self.waiting
        return (w is not None and running is not None and (self.own(w.graph_id) or not running.own)
                and now - running.progress_at > ABANDON_AFTER_S)

    def pending(self, sid: int) -> bool:
        """Whether ``sid`` is a solve that may still start: not requested yet, or the waiting one."""
        return not self.was_requested(sid) or (self.waiting is not None and sid == int(self.waiting.solve_id))

    def window(self, sid: int, k: int, running: Running | None) -> str | None:
        """None where iteration ``k`` of solve ``sid`` may be buffered, else why not."""
        if running is not None and sid == running.solve_id:
            if running.k - 1 <= k <= running.k + ITERATION_WINDOW:
                return None
            return f"iteration outside the window of solve {sid} (at iteration {running.k})"
        if self.pending(sid) and 0 <= k <= ITERATION_WINDOW:
            return None
        if self.was_requested(sid):
            return "stale (that solve is over or was superseded)"
        return f"iteration beyond {ITERATION_WINDOW} of a solve not requested"

    def keeps(self, sid: int, current: int | None) -> bool:
        """Whether buffered messages of solve ``sid`` are kept when a buffer is full: the node's
        ``current`` solve's (None: none yet) and the waiting request's; early messages of solves
        not requested go first."""
        return sid == current or (self.waiting is not None and sid == int(self.waiting.solve_id))
