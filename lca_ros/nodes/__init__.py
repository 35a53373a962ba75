"""The ADMM layers as ROS 2 nodes, one process each (``lca-ros run NODE SCENARIO ...``).
They import core, the API (problems), the transport (:mod:`lca_ros.graph`) and viz (markers); never the CLI.

Modules: :mod:`.planner`, :mod:`.tracker`, :mod:`.dual`, :mod:`.plant` (the nodes); :mod:`.solver`
(what the three solver nodes share: the solve in progress, buffers, request ordering);
:mod:`.protocol` (messages <-> arrays); :mod:`.params` (the ROS parameters, from the settings'
declarations); :mod:`.rejections` (dropped messages, rate-limited logs); :mod:`.process` (signals,
spin loop, heartbeat, readiness); :mod:`.run` (build and spin one node); :mod:`.summary` (the
plant summary's schema).

``/lca/planner`` (eq. 6a), ``/lca/tracker`` (eq. 6b), ``/lca/dual`` (eq. 6c) and the simulated
``/lca/plant``. Each class is thin: the constructor creates publishers, subscriptions and
timers; the callbacks parse a message, call :mod:`lca_ros.core` and publish. Every process
resolves the same :class:`~lca_ros.api.Spec` (``api.resolve`` is deterministic), so the nodes
agree on the problem. Protocol (solve ``s``, iteration ``k``)::

    plant   SolveRequest(s, x0, u_init)                       -> planner, tracker, dual
    dual    Dual(s, 0): v^0 = w^0 = 0, rho^0                  -> planner, tracker, plant
    tracker Trajectory(s, 0): x^0 = rollout(u^0), u^0         -> planner, dual  (no gains; the one rollout:
                                                                 the planner and the dual load no JAX)
    planner Reference(s, k+1) from Dual(s, k) + Trajectory(s, k)
    tracker Trajectory(s, k)  from Reference(s, k) + Dual(s, k-1)
    dual    Dual(s, k)        from Reference(s, k) + Trajectory(s, k); converged / finished end it
"""

from ..graph.topics import NODES

__all__ = ["NODES"]
