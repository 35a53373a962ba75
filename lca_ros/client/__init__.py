"""Clients of serving graphs (``lca-ros launch SCENARIO --serve``): :class:`GraphClient` sends
``Solve`` goals from a script or from inside another rclpy node (:mod:`.graph`).

It imports the transport (``graph``), the nodes' message conversions and goal digest (``nodes``)
and the core's result type; nothing below it imports the client but the CLI.
"""

from .graph import (
    IN_FLIGHT,
    ClientError,
    FleetError,
    GoalRejected,
    GraphAnswer,
    GraphClient,
    NoServer,
    ServerLost,
    discover,
    solve_all,
)

__all__ = ["IN_FLIGHT", "ClientError", "FleetError", "GoalRejected", "GraphAnswer", "GraphClient", "NoServer",
           "ServerLost", "discover", "solve_all"]
