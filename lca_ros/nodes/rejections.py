"""Messages a node refuses: dropped with one rate-limited log line per (topic, reason).

A callback wrapped in :func:`guarded` drops a message it cannot take (any exception but an
infeasible plan, which is the user's problem and fatal) and logs why through the node object's
:class:`~lca_ros.graph.ratelog.RateLimitedLog`; the node keeps running.
"""

from __future__ import annotations

import functools

from ..core.planner import InfeasiblePlanError
from ..graph.arrays import ros_type
from ..graph.ratelog import RateLimitedLog
from ..graph.topics import TOPICS, full_name

__all__ = ["READ_TOPICS", "guarded", "reject", "rejection_log"]

#: The topic each message type is read from by the layer nodes (the plant and the launcher, which
#: read the solution topics, say their own in ``read_topics``), for the rejection log.
READ_TOPICS = {TOPICS[t].kind: t for t in ("solve_request", "reference", "trajectory", "dual", "goal")}


def rejection_log(obj) -> RateLimitedLog:
    """The node object's :class:`~lca_ros.graph.ratelog.RateLimitedLog` (created on first use)."""
    log = getattr(obj, "_rejections", None)
    if log is None:
        log = obj._rejections = RateLimitedLog(obj.node.get_logger())
    return log


def reject(obj, msg, reason: str) -> None:
    """Log (rate limited: topic, reason) that ``obj``'s node dropped ``msg``."""
    kind = ros_type(msg).split("/")[-1]
    name = getattr(obj, "read_topics", READ_TOPICS).get(kind)
    topic = kind if name is None else full_name(name, obj.node.namespace)
    where = f"solve {getattr(msg, 'solve_id', '?')}, iteration {getattr(msg, 'iteration', '?')}"
    rejection_log(obj).warn(topic, f"{kind}: {reason}",
                            line=f"rejected a sample on {topic}: {kind} ({where}): {reason}")


def guarded(method):
    """``method(self, msg)`` that drops a message it cannot take (see the module docstring)."""

    @functools.wraps(method)
    def wrapper(self, msg):
        try:
            return method(self, msg)
        except InfeasiblePlanError:
            raise
        except Exception as e:  # noqa: BLE001  (a hostile sample must not end the node)
            reject(self, msg, str(e) if isinstance(e, ValueError) else f"{type(e).__name__}: {e}")
    return wrapper
