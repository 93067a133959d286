"""The interface contract between the monopod's hardware (or simulator) and its controller.

Everything a hardware-driver author needs lives here: the robot description
(:mod:`monopod_msgs_py.robot`), the per-tick sensor sample, per-stride command and target
changes (:mod:`monopod_msgs_py.samples`), the sensor model (:mod:`monopod_msgs_py.sensors`),
the contact-detection rule both sides apply to the foot force sensor
(:mod:`monopod_msgs_py.contact_rule`), the motor driver law the simulator runs and a driver
calls (:mod:`monopod_msgs_py.driver`), the ROS 2 topics, types, frames and QoS
(:mod:`monopod_msgs_py.topics`, :mod:`monopod_msgs_py.convert`) and the ``main()`` of every
node (:mod:`monopod_msgs_py.node_main`). No module here imports the simulator or the
controller; only :mod:`~monopod_msgs_py.convert` imports ROS message packages and only
:mod:`~monopod_msgs_py.node_main` imports rclpy.
"""
