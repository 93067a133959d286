"""Robot state publisher and robot-side markers: the 3-D view from the robot's own topics.

Works with any driver (simulator or hardware): it reads only the contract's sensor topics,
the controller's state estimate and predicted touchdown point, and publishes

* ``/robot_description`` (std_msgs/String, transient local): the URDF of
  :mod:`monopod_viz.description` for the ``robot.*`` parameters (or ``description_file``);
* ``/tf`` (tf2_msgs/TFMessage): odom -> base_link -> leg -> foot from the *measured* joint
  states and the body state of ``body_topic`` (default the estimate), one message per body
  state with the joint state of the same stamp, and ``/tf_static`` (transient local) the fixed
  foot -> foot_sensor (robot_state_publisher's job; that node is C++ and not installable from
  the package index);
* ``/monopod/robot_markers``: force arrow with its scale, estimated body, predicted and
  measured touchdown points (:func:`monopod_viz.markers.robot_markers`) at ``marker_rate_hz``
  of stamp time;
* ``/monopod/markers`` (in simulation): the scene (:mod:`monopod_viz.scene`) drawn from the
  simulator's soil truth (``/monopod/sim/terrain``, ``/monopod/sim/footprints``) and ground
  truth, at ``marker_rate_hz`` of the ground truth's stamps.

Every stamp is on the run's clock: the description and ``/tf_static`` go out with the first
joint state (its stamp), so that a bag of a driver on an epoch clock holds nothing at 0.

Run: ``python -m monopod_viz.node --ros-args -p robot.body_mass_kg:=4.0`` (console script
``monopod_viz``).
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

from geometry_msgs.msg import Point, PointStamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from monopod_msgs_py import contact_rule, convert, sensor_registry, topics
from monopod_msgs_py.diagnostics import Level, RunClock, Status
from monopod_msgs_py.node_main import EXIT_OK, run_node, running, spin
from monopod_msgs_py.node_params import (ParamError, declare, declare_raw,
                                         declare_robot_section, refuse_unknown,
                                         robot_section_from)
from monopod_msgs_py import cdr
from monopod_msgs_py.point_cloud import from_cloud
from monopod_msgs_py.polled import Handler, PolledSubscriptions
from monopod_viz import description, kinematics, markers
from monopod_viz.scene import SoilScene
from monopod_viz.tf_stream import TfPairer, static_tf_message, tf_message

NODE_NAME = "monopod_viz"
BODY_TOPICS = (topics.STATE_ESTIMATE.name, topics.GROUND_TRUTH.name)
WRITER_DEPTH = 1000
STARTUP_TIMEOUT_S = 60.0     # the simulator's own wait for its subscribers
MAX_TOUCHDOWNS = 12          # touchdown points drawn (the latest ones)
# Their values come in registry column order: (force_axial, force_lateral) and (leg_angle,
# leg_length, leg_angle_rate, leg_length_rate).
_FORCE = sensor_registry.DECODER_BY_TOPIC[topics.FOOT_FORCE.name]
_JOINTS = sensor_registry.DECODER_BY_TOPIC[topics.JOINT_STATES.name]


class RobotVizNode(Node):
    """See the module docstring.

    Parameters (ROS)
    ----------------
    robot.*, gravity_mps2, sensors.*, thresholds.* : float
        The robot-and-contact section (:mod:`monopod_msgs_py.robot_section`): the robot of
        the generated URDF, and the contact rule the driver and the controller apply
        (measured touchdown points are drawn at its touchdown ticks); defaults: the Table 2
        robot on Earth.
    description_file : str
        URDF file to publish instead of the generated one ("" = generate).
    body_topic : str
        Odometry topic giving odom -> base_link: the estimate (default) or, in simulation,
        ``/monopod/ground_truth``.
    marker_rate_hz : float
        Marker rate in stamp (sim) time [Hz].
    force_scale_m_per_N : float
        Length of the force arrow per newton [m/N].
    wait_for_tf_subscribers : int
        Matched ``/tf`` subscriptions (a recorder) to wait for before subscribing to the
        sensors.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.uses_global_arguments = kwargs.get("use_global_arguments", True)   # node_params
        section_values = declare_robot_section(self)
        path = declare(self, "description_file", "", "URDF to publish (empty: generate)", str)
        self.body_topic = declare(self, "body_topic", topics.STATE_ESTIMATE.name,
                                  "odometry topic for odom -> base_link", str,
                                  lambda v: v in BODY_TOPICS, f"(one of {', '.join(BODY_TOPICS)})")
        rate = declare(self, "marker_rate_hz", topics.MARKER_RATE_HZ, "marker rate [Hz]",
                       float, lambda v: 0 < v <= 1e5, "in (0, 100000] Hz")
        self.force_scale = declare(self, "force_scale_m_per_N", markers.FORCE_SCALE_M_PER_N,
                                   "force arrow length per newton [m/N]", float,
                                   lambda v: 0 < v <= 100, "in (0, 100] m/N")
        self._tf_subscribers = declare(
            self, "wait_for_tf_subscribers", 0, "matched /tf subscriptions (a recorder) to wait "
            "for before subscribing to the sensors, which a driver waits for before its first "
            "tick", int, lambda v: v >= 0, ">= 0")
        declare_raw(self, "executor", "events", "executor: events or single_threaded")
        refuse_unknown(self)
        # The robot's section (its defaults: the Table 2 robot on Earth): the URDF's robot,
        # and the contact rule the driver and the controller apply.
        section = robot_section_from(section_values, required=False)
        self.robot = section.robot
        self._thresholds = section.contact_thresholds
        self._marker_period_ns = round(1e9 / rate)
        try:
            self.urdf = Path(path).read_text() if path else description.urdf(self.robot)
        except OSError as exc:
            raise ParamError(f"parameter description_file: {exc}") from None
        self.get_logger().info(section.describe())

        self._description_pub = self.create_publisher(
            String, topics.ROBOT_DESCRIPTION.name, topics.ROBOT_DESCRIPTION.qos.profile())
        self._static_pub = self.create_publisher(TFMessage, topics.TF_STATIC.name,
                                                 topics.TF_STATIC.qos.profile())
        self.run_clock = RunClock()       # the driver's clock, from the first joint state
        # Deep writer histories (not part of QoS matching): a recorder that falls behind a
        # lockstep graph must not lose transforms or markers.
        self._tf_pub = self.create_publisher(TFMessage, topics.TF.name, dataclasses.replace(
            topics.TF.qos, depth=WRITER_DEPTH).profile())
        self._marker_pub = self.create_publisher(MarkerArray, topics.ROBOT_MARKERS.name,
                                                 dataclasses.replace(topics.ROBOT_MARKERS.qos,
                                                                     depth=WRITER_DEPTH).profile())
        self._scene_pub = self.create_publisher(MarkerArray, topics.MARKERS.name,
                                                dataclasses.replace(topics.MARKERS.qos,
                                                                    depth=WRITER_DEPTH).profile())
        self._scene: SoilScene | None = None
        self._scene_slot = -1
        for topic, callback in ((topics.SIM_TERRAIN, self._on_terrain),
                                (topics.SIM_FOOTPRINTS, self._on_footprints)):
            self.create_subscription(PointCloud2, topic.name, callback, topic.qos.profile())
        self.create_subscription(Odometry, topics.GROUND_TRUTH.name, self._on_truth,
                                 topics.GROUND_TRUTH.qos.profile())
        self.sensor_qos = dataclasses.replace(topics.SENSOR_QOS, depth=1000).profile()
        """QoS of the sensor subscriptions."""
        body = topics.BY_NAME[self.body_topic]
        self.create_subscription(Odometry, body.name, self._on_body, body.qos.profile())
        self.create_subscription(PointStamped, topics.PREDICTED_TOUCHDOWN.name,
                                 self._on_predicted, topics.PREDICTED_TOUCHDOWN.qos.profile())
        self.polled = PolledSubscriptions(self)     # the sensor topics (subscribe_sensors)
        self._pairer = TfPairer()
        self._in_contact = False
        self._joints: tuple[float, float] | None = None     # latest (gamma, l)
        self._body: tuple[float, float] | None = None       # latest body (x, z)
        self._predicted: list[Point] = []
        self._measured: list[Point] = []
        self._marker_slot = -1
        self.tf_count = 0
        self.callbacks = 0
        self.get_logger().info(f"publishing {topics.ROBOT_DESCRIPTION.name} "
                               f"({len(self.urdf)} chars), {topics.TF.name} from "
                               f"{topics.JOINT_STATES.name} + {self.body_topic}")

    def wait_for_tf_subscribers(self, timeout_s: float = STARTUP_TIMEOUT_S,
                                stopped=lambda: False) -> bool:
        """Block until ``wait_for_tf_subscribers`` subscriptions are matched on ``/tf`` (DDS
        discovery runs without spinning), or ``stopped()``; whether they are."""
        deadline = time.monotonic() + timeout_s
        while self._tf_pub.get_subscription_count() < self._tf_subscribers:
            if stopped():
                return False
            if time.monotonic() > deadline:
                self.get_logger().warning(f"fewer than {self._tf_subscribers} /tf subscribers "
                                          f"after {timeout_s:g} s; starting anyway")
                return False
            time.sleep(0.02)
        return True

    def sensor_handlers(self) -> dict[str, Handler]:
        """The sensor topics this node reads, each with its handler of serialized messages."""
        # Raw CDR and struct decoding: two 1 kHz topics cost ~5 us a message this way
        # instead of ~60 us through rclpy's deserializer.
        return {topics.JOINT_STATES.name: self._on_joints, topics.FOOT_FORCE.name: self._on_force}

    def subscribe_sensors(self) -> None:
        """Subscribe to the sensor topics (polled: taken once a millisecond by the node's loop,
        not a callback a message). Called after :meth:`wait_for_tf_subscribers`: a driver
        starts once its sensor topics have their subscribers, so a recorder then gets the
        transforms from the first tick."""
        # The IMU is not needed for the view, but a driver waits for a number of subscribers
        # on each sensor topic before its first tick, and this node must count on all three.
        handlers = {**self.sensor_handlers(), topics.IMU.name: _ignore}
        for name, handler in handlers.items():
            self.polled.add(topics.BY_NAME[name].msg_class(), name, handler, self.sensor_qos)

    def drain(self, executor, idle_s: float = 0.2, limit_s: float = 1.5) -> None:
        """Process what is still queued (a node behind a finished lockstep run), then wait
        until the transforms and markers are acknowledged (a recorder gets them all). Bounded
        by ``limit_s``: a node stopped mid-run would drain a live stream forever (launch stops
        it only after the recorder has settled, so nothing is left behind then)."""
        deadline = time.monotonic() + limit_s
        last, quiet_since = -1, time.monotonic()
        while time.monotonic() < deadline:
            self.polled.take_all()
            executor.spin_once(timeout_sec=0.05)
            if self.callbacks != last:
                last, quiet_since = self.callbacks, time.monotonic()
            elif time.monotonic() - quiet_since > idle_s:
                break
        for pub in (self._tf_pub, self._marker_pub, self._scene_pub):
            pub.wait_for_all_acked(Duration(seconds=2.0))

    def diagnostics(self) -> list[Status]:
        """This node's health (``/diagnostics`` at 1 Hz): sensor messages taken, transforms
        published."""
        return [Status(f"{self.get_name()}: view", Level.OK if self.callbacks else Level.STALE,
                       f"{self.tf_count} transforms published" if self.callbacks
                       else "waiting for sensor messages",
                       {"sensor_messages": self.callbacks, "transforms": self.tf_count,
                        "touchdowns_measured": len(self._measured)})]

    def _publish_poses(self, poses) -> None:
        for pose in poses:
            self._tf_pub.publish(tf_message(pose))
            self.tf_count += 1

    def _on_joints(self, data: bytes) -> None:
        self.callbacks += 1
        # The registry's fixed layout (one struct unpack); any other layout in full.
        values = _JOINTS.values(data)
        if values is None:
            ns, angle, length, _, _ = cdr.joint_states(data)
        else:
            sec, nanosec, angle, length, _, _ = values
            ns = sec * 1_000_000_000 + nanosec
        if self.run_clock.now_ns() is None:       # the run's first tick
            self._description_pub.publish(String(data=self.urdf))
            self._static_pub.publish(static_tf_message(ns))
        self.run_clock.observe(ns)
        self._joints = (angle, length)
        self._publish_poses(self._pairer.add_joints(ns, angle, length))

    def _on_body(self, msg: Odometry) -> None:
        p = msg.pose.pose.position
        self._body = (p.x, p.z)
        self._publish_poses(self._pairer.add_body(convert.time_to_ns(msg.header.stamp),
                                                  p.x, p.z))

    def _on_terrain(self, msg: PointCloud2) -> None:
        self._scene = SoilScene(from_cloud(msg, ("x", "z", "k_g")))

    def _on_footprints(self, msg: PointCloud2) -> None:
        if self._scene is not None:
            self._scene.set_footprints(from_cloud(msg, ("x", "z", "depth_m")))

    def _on_truth(self, msg: Odometry) -> None:
        """Scene markers on the marker grid of the ground truth's stamps."""
        self.callbacks += 1
        ns = convert.time_to_ns(msg.header.stamp)
        slot = ns // self._marker_period_ns
        if self._scene is None or slot == self._scene_slot:
            return
        self._scene_slot = slot
        p = msg.pose.pose.position
        foot = kinematics.foot_position(p.x, p.z, *self._joints) if self._joints else None
        self._scene_pub.publish(self._scene.markers(ns, (p.x, p.z), foot))

    def _on_predicted(self, msg: PointStamped) -> None:
        self._predicted = (self._predicted + [msg.point])[-MAX_TOUCHDOWNS:]

    def _on_force(self, data: bytes) -> None:
        self.callbacks += 1
        values = _FORCE.values(data)
        if values is None:
            ns, axial, lateral = cdr.wrench(data)
        else:
            sec, nanosec, axial, lateral = values
            ns = sec * 1_000_000_000 + nanosec
        touching = contact_rule.next_in_contact(self._in_contact, axial,
                                                self._thresholds.touchdown_N,
                                                self._thresholds.liftoff_N)
        if touching and not self._in_contact and self._body and self._joints:
            # The touchdown tick of the contact rule: where the robot believes its foot is.
            x, z = kinematics.foot_position(*self._body, *self._joints)
            self._measured = (self._measured + [Point(x=x, z=z)])[-MAX_TOUCHDOWNS:]
        self._in_contact = touching
        slot = ns // self._marker_period_ns     # markers on a fixed grid of stamp time
        if slot != self._marker_slot:
            self._marker_slot = slot
            self._marker_pub.publish(markers.robot_markers(
                ns, axial, lateral, self._body, self._predicted, self._measured,
                self.force_scale))


def _ignore(data: bytes) -> None:
    """Handler of a topic subscribed only to be counted
    (:meth:`RobotVizNode.subscribe_sensors`)."""


def hosted(params_file: str, polled: PolledSubscriptions) -> RobotVizNode:
    """A viz node in another node's process (the recorder's, :mod:`monopod_bag.record_node`),
    reading the sensor messages that process takes.

    Its parameters are the ``monopod_viz`` section of ``params_file`` only (the host's own
    ``--ros-args`` are not its); ``polled`` is the host's polled subscriptions, which its
    handlers (:meth:`RobotVizNode.sensor_handlers`) join and which :meth:`~RobotVizNode.drain`
    then takes. It subscribes to no sensor topic itself: each tick's messages are delivered to
    the process once, not once to each node (measured on 2 cores: every delivery of the three
    1 kHz topics to a reader costs the reader ~0.16 of a core, and the writer ~0.05 a reader).

    Raises
    ------
    ParamError
        A bad parameter in its section.
    """
    node = RobotVizNode(cli_args=["--ros-args", "--params-file", params_file],
                        use_global_arguments=False)
    node.polled = polled
    return node


def _prepare(node: RobotVizNode) -> None:
    # Before the node joins its executor, which takes the entities a node has then.
    node.wait_for_tf_subscribers(stopped=lambda: not running())
    node.subscribe_sensors()


def _spin_and_drain(node: RobotVizNode, executor) -> int:
    spin(node, executor)
    node.drain(executor)
    return EXIT_OK


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_viz``: 0 on a clean stop, 2 on bad parameters.

    On SIGINT / SIGTERM the node drains its queues before it exits (:meth:`RobotVizNode.drain`).
    """
    return run_node(RobotVizNode, label=NODE_NAME, args=sys.argv if args is None else args,
                    executor="events", prepare=_prepare, body=_spin_and_drain)


if __name__ == "__main__":
    sys.exit(main())
