"""Seeing the robot: URDF, transforms, markers, the live Foxglove view and bag animation.

Pure modules (no rclpy): :mod:`~monopod_viz.description` (URDF from RobotParams),
:mod:`~monopod_viz.kinematics` (odom -> base_link -> leg -> foot transforms),
:mod:`~monopod_viz.tf_cdr` (tf2_msgs/TFMessage CDR without its typesupport),
:mod:`~monopod_viz.tf_stream` (transforms from the contract topics' CDR bytes),
:mod:`~monopod_viz.markers` (visualization_msgs markers), :mod:`~monopod_viz.foxglove_live`
(Foxglove WebSocket server), :mod:`~monopod_viz.animate_bag`. Node modules (rclpy):
:mod:`~monopod_viz.node` (robot description and robot-side markers),
:mod:`~monopod_viz.bridge_node` (ROS graph -> Foxglove).
"""
