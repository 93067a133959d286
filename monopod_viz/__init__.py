"""Seeing the robot: URDF, transforms, markers, the live Foxglove view and bag animation.

Pure modules (no rclpy): :mod:`~monopod_viz.description` (URDF from RobotParams),
:mod:`~monopod_viz.kinematics` (odom -> base_link -> leg -> foot transforms),
:mod:`~monopod_viz.tf_stream` (joint states paired with body states, ``TFMessage``),
:mod:`~monopod_viz.markers` and :mod:`~monopod_viz.scene` (visualization_msgs markers),
:mod:`~monopod_viz.foxglove_live`
(Foxglove WebSocket server), :mod:`~monopod_viz.headless_live` (``monopod run --foxglove``),
:mod:`~monopod_viz.animate_bag` (``monopod animate BAG``). Node modules (rclpy):
:mod:`~monopod_viz.node` (robot description, ``/tf``, robot-side markers) and
:mod:`~monopod_viz.bridge_node` (ROS graph -> Foxglove). See ``docs/visualization.md``.
"""
