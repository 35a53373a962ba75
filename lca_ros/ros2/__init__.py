"""The rclpy transport of lca_ros: ROS 2 Jazzy's rclpy (Fast DDS from the PyPI wheels, or any rmw).

Lives here: :mod:`.env` (the loopback-only environment every rclpy process starts with),
:mod:`.node` (:class:`~.node.RosNode`, an ``rclpy.node.Node`` behind the small node interface the
layer nodes are written against, with declared, described parameters), :mod:`.introspect` (topic
list/echo/hz and node list/info on rclpy's graph API), :mod:`.params` (``lca-ros param``),
:mod:`.bag` (rosbag2 recording from rclpy's serialized messages). Imports rclpy and the generated
interfaces, never :mod:`lca_ros.core` or the Cyclone runtime (:mod:`lca_ros.graph`).
"""
