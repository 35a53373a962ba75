"""What each node says on ``/diagnostics`` (:mod:`lca_ros.graph.diagnostics` publishes it).

Every node: its lifecycle state, the samples it refused (rate-limited log's count, and those not
authentic), the other nodes' liveliness as its watch sees it (alive, suspect: a lapse its signed
signs of life contradict, expected, unseen, lost; a confirmed loss is ERROR, naming the node: a
foreign writer's false alarm leaves it OK);
then the layer's own figures (``health()`` of the node object: the solve under way, the last
solve's iterations and residuals, the plant's goal queue and MPC overruns).
"""

from __future__ import annotations

from ..graph.diagnostics import ERROR, WARN, Health

__all__ = ["node_health"]


def node_health(node, obj, watch=None) -> Health:
    """The :class:`~lca_ros.graph.diagnostics.Health` of ``node`` (a RosNode) running ``obj``
    (its layer object, None before configure) and watching the others with ``watch``."""
    h = obj.health() if obj is not None and hasattr(obj, "health") else Health()
    state = node.lifecycle_state
    log = getattr(obj, "_rejections", None)
    h.values = {"state": state, "rejected_samples": 0 if log is None else log.total,
                "unauthentic_samples": node.unauthentic, **h.values}
    if state != "active":
        h.raise_to(WARN, f"{state}: not serving")
    if watch is not None:  # each watched node as the watch sees it (lca_ros.graph.liveliness.Watch.status)
        status = {name: watch.status(name) for name in watch.names.values()}
        for name, (level, why) in sorted(status.items()):
            h.values[f"node {name}"] = f"{level}: {why}"
            if level == "lost":
                h.raise_to(ERROR, f"node {name} lost ({why})")
        h.values["watched_alive"] = ", ".join(n for n, (lv, _) in status.items() if lv in ("alive", "suspect")) or None
    return h
