"""lca_ros: optimal control as a layered control architecture (ADMM), as a ROS 2 node graph.

The math lives in :mod:`lca_ros.core` (no middleware); the systems in
:mod:`lca_ros.systems`; the paper's scenarios in :mod:`lca_ros.scenarios`; the node
ROS 2 side (rclpy: nodes, messages, introspection, bags) in :mod:`lca_ros.graph` and the four nodes in
:mod:`lca_ros.nodes`.
"""

__version__ = "0.1.0"
