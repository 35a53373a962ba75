"""The ROS 2 side of lca_ros, on rclpy (ROS 2 Jazzy's wheels: Fast DDS, or any rmw of a ROS install).

Lives here: :mod:`.node` (:class:`~.node.RosNode`, an ``rclpy.node.Node`` with its executor and
typed, described parameters), :mod:`.msgs` (the generated message classes), :mod:`.arrays` (numpy
<-> ``float64[]`` fields, dimension checks), :mod:`.qos`, :mod:`.env` (the loopback-only
environment), :mod:`.introspect` (topic list/echo/hz, node list/info), :mod:`.params`
(``lca-ros param``), :mod:`.bag` (rosbag2 MCAP).
May import rclpy, the generated interfaces and rosbags; nothing else of lca_ros.
"""
