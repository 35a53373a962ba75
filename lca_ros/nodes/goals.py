"""The serving plant's goal policy, pure: which ``Solve`` goal runs, which wait, which are refused.

No middleware here (tested without DDS, ``tests/nodes/test_goals.py``); the plant's action server
(:mod:`.server`) asks :class:`GoalQueue` and does what it answers.

- **One goal executes at a time**; the others wait in FIFO order, at most ``limit`` of them
  (:data:`QUEUE_LIMIT`); one more is rejected with the reason ``queue_full``. The executing goal's
  own MPC re-solves are not goals: they run inside it, before any waiting goal.
- **Serving**: goals are taken only while the graph serves (every node active). Otherwise a new
  goal is rejected with the reason (``unconfigured``, ``inactive``, ``layer_inactive:<node>``,
  ``shutting_down``), and :meth:`GoalQueue.stop_serving` aborts the executing goal and every waiting
  one with that reason.
- **Cancel**: a waiting goal is removed at once; the executing one is stopped by the server (within
  one ADMM iteration, or one plant step while executing) and then :meth:`GoalQueue.finish` starts
  the next.

Each decision is a :class:`Decision`: ``start`` (run it now), ``wait`` (queued), ``reject``
(with its reason), ``cancel_now`` (the executing goal: stop it), ``removed`` (a waiting goal, out of
the queue), or ``unknown`` (no such goal: already finished).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

__all__ = ["QUEUE_LIMIT", "Decision", "GoalQueue", "check_goal"]

#: Goals that may wait behind the executing one.
QUEUE_LIMIT = 8


@dataclass(frozen=True)
class Decision:
    """What the server does with a goal: ``action`` (see the module docstring) and, for a
    rejection or an abort, ``reason``."""

    action: str
    reason: str | None = None


class GoalQueue:
    """The goals of one server: ``executing`` (a goal id or None), ``waiting`` (FIFO) and whether
    it serves (``why_not``: None while serving, else the reason a new goal is rejected)."""

    def __init__(self, limit: int = QUEUE_LIMIT) -> None:
        if limit < 0:
            raise ValueError(f"a goal queue's limit must be >= 0, got {limit}")
        self.limit = int(limit)
        self.executing = None
        self.waiting: deque = deque()
        self.why_not: str | None = "unconfigured"

    def __len__(self) -> int:
        """Goals held: the executing one and those waiting."""
        return len(self.waiting) + (self.executing is not None)

    def refusal(self) -> str | None:
        """Why a new goal would be rejected now (not serving, the queue full), or None."""
        if self.why_not is not None:
            return self.why_not
        if self.executing is not None and len(self.waiting) >= self.limit:
            return f"queue_full: {len(self.waiting)} goals wait (limit {self.limit})"
        return None

    def submit(self, goal_id) -> Decision:
        """A new goal (already checked for content): start it, queue it, or reject it."""
        why = self.refusal()
        if why is not None:
            return Decision("reject", why)
        if self.executing is None:
            self.executing = goal_id
            return Decision("start")
        self.waiting.append(goal_id)
        return Decision("wait")

    def cancel(self, goal_id) -> Decision:
        """A cancel request for ``goal_id``."""
        if goal_id == self.executing:
            return Decision("cancel_now")
        if goal_id in self.waiting:
            self.waiting.remove(goal_id)
            return Decision("removed")
        return Decision("unknown")

    def finish(self, goal_id):
        """Goal ``goal_id`` ended (succeeded, aborted or canceled): the next goal to start, or None."""
        if goal_id == self.executing:
            self.executing = None
        elif goal_id in self.waiting:
            self.waiting.remove(goal_id)
        if self.executing is None and self.waiting and self.why_not is None:
            self.executing = self.waiting.popleft()
            return self.executing
        return None

    def serve(self) -> None:
        """Every node is active: new goals are taken."""
        self.why_not = None

    def stop_serving(self, reason: str) -> list:
        """No more goals (``reason``): the goals to abort with it, the executing one first. The
        queue is empty afterwards."""
        self.why_not = str(reason)
        aborted = ([self.executing] if self.executing is not None else []) + list(self.waiting)
        self.executing = None
        self.waiting.clear()
        return aborted


def check_goal(problem, x0, goal, max_iters: int, tol: float, deadline_s: float, robot: bool = False) -> str | None:
    """Why a ``Solve`` goal is malformed (None: it is not): ``x0`` (``[n]`` or empty), ``goal`` (the
    goal's coordinates, ``[len(goal_index)]`` or empty), the per-goal ``max_iters`` (0: the
    server's), ``tol`` (0: the server's) and ``deadline_s`` (0: none) as the goal carries them;
    ``robot``: the start is the robot's odometry, so a goal with a start state is refused."""
    import numpy as np  # noqa: PLC0415  (the policy above needs none)

    from .protocol import goal_rejected  # noqa: PLC0415  (the workspace rule of every goal)

    x0, goal = np.asarray(x0, dtype=float), np.asarray(goal, dtype=float)
    if x0.size:
        if robot:
            return "x0 given, but the start of a robot's goal is its odometry (send x0 empty)"
        if x0.shape != (problem.n,):
            return f"x0 has {x0.size} values, the state is {problem.n}-D"
        if not np.all(np.isfinite(x0)):
            return f"x0 is not finite: {x0.tolist()}"
    if goal.size:
        if goal.shape != (len(problem.goal_index),):
            return f"goal has {goal.size} values, expected {len(problem.goal_index)} (the goal's coordinates)"
        why = goal_rejected(problem, goal)
        if why is not None:
            return f"goal {goal.tolist()}: {why}"
    if not (np.isfinite(tol) and tol >= 0):
        return f"tol must be a finite number >= 0 (0: the server's), got {tol}"
    if not np.isfinite(deadline_s) or deadline_s < 0:
        return f"deadline must be a positive duration (zero: none), got {deadline_s:g} s"
    if int(max_iters) < 0:
        return f"max_iters must be >= 0 (0: the server's), got {max_iters}"
    return None
