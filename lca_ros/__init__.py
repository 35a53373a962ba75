"""lca_ros: optimal control as a layered control architecture (ADMM), as a ROS 2 node graph.

The math lives in :mod:`lca_ros.core` (no middleware); the systems in :mod:`lca_ros.systems`;
the built-in scenarios in the top-level ``sim/``, read by :mod:`lca_ros.scenarios`; the Python
API in :mod:`lca_ros.api`; the ROS 2 transport (rclpy) in :mod:`lca_ros.graph` and the four nodes
in :mod:`lca_ros.nodes`; the paper's studies and the benchmark in :mod:`lca_ros.experiments`;
the command line in :mod:`lca_ros.cli`.
"""

__version__ = "0.1.0"
