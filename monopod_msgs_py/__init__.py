"""The interface contract between the monopod's hardware (or simulator) and its controller.

Everything a hardware-driver author needs lives here: the robot description
(:mod:`monopod_msgs_py.robot`), the per-tick sensor sample and per-stride command
(:mod:`monopod_msgs_py.samples`), the contact-detection rule both sides apply to the foot
force sensor (:mod:`monopod_msgs_py.contact_rule`), and the ROS 2 topics, types, frames and
QoS (:mod:`monopod_msgs_py.topics`, :mod:`monopod_msgs_py.convert`). No module here imports
the simulator; only :mod:`monopod_msgs_py.convert` imports ROS message packages.
"""
