"""The ROS 2 topic contract: names, message types, QoS, rates, frames and directions.

A hardware driver replaces the simulator by publishing every ``SENSOR`` topic and subscribing
to every ``COMMAND`` topic exactly as described here; nothing else is required of it. The
``TRUTH`` and ``CLOCK`` topics exist only in simulation; the controller never subscribes to
them. Field-level meanings are documented in :mod:`monopod_msgs_py.convert` and
``docs/contract.md``.

This module imports no ROS package at import time (the headless runner uses it without ROS):
message classes and ``rclpy`` QoS profiles are built on demand.
"""
from __future__ import annotations

import enum
import importlib
from dataclasses import dataclass
from typing import Any

CONTRACT_VERSION = "2.1"
"""Version of the contract (docs/contract.md, "Changelog"); a driver states the one it meets."""
SENSOR_RATE_HZ = 1000.0
"""Default sensor tick rate [Hz]; one message per sensor topic per tick."""
TRUTH_RATE_HZ = 100.0
"""Default ground-truth publishing rate [Hz] (decimated: it is for logging, not control)."""
ESTIMATE_RATE_HZ = 100.0
"""Default state-estimate publishing rate [Hz] (decimated, diagnostic only)."""
MARKER_RATE_HZ = 30.0
"""Default visualization rate [Hz]."""

FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_FOOT_SENSOR = "foot_sensor"
FRAME_LEG = "leg"
FRAME_FOOT = "foot"

JOINT_NAMES: tuple[str, str] = ("leg_angle", "leg_length")
"""Order of the joints in ``/monopod/joint_states`` (receivers must still look up by name)."""
COMMAND_JOINT_NAMES: tuple[str, str] = ("leg_angle", "stride")
"""Entries of ``/monopod/stride_command``: the hip joint target and the stride-index entry."""


class Direction(enum.Enum):
    """Who talks on a topic, seen from the controller."""

    SENSOR = "sensor"      # driver (simulator or hardware) -> controller
    COMMAND = "command"    # controller -> driver
    ESTIMATE = "estimate"  # controller -> anyone (diagnostics)
    TRUTH = "truth"        # simulator -> logging only; never read by the controller
    VIZ = "viz"            # viewers: monopod_viz -> RViz / Foxglove
    CLOCK = "clock"        # simulator -> everyone running on sim time
    DIAGNOSTICS = "diagnostics"  # every node -> operators (1 Hz health)


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as plain data (the subset of QoS the contract fixes).

    Attributes
    ----------
    reliability : str
        ``"reliable"`` or ``"best_effort"``.
    durability : str
        ``"volatile"`` or ``"transient_local"``.
    history : str
        ``"keep_last"`` or ``"keep_all"``.
    depth : int
        Queue depth for ``keep_last``.
    """

    reliability: str
    durability: str
    history: str = "keep_last"
    depth: int = 10

    def __post_init__(self) -> None:
        allowed = {"reliability": ("reliable", "best_effort"),
                   "durability": ("volatile", "transient_local"),
                   "history": ("keep_last", "keep_all")}
        for field, values in allowed.items():
            if getattr(self, field) not in values:
                raise ValueError(f"QosSpec.{field} must be one of {values}, "
                                 f"got {getattr(self, field)!r}")
        if self.depth < 1:
            raise ValueError(f"QosSpec.depth must be >= 1, got {self.depth!r}")

    def profile(self) -> Any:
        """The equivalent ``rclpy.qos.QoSProfile`` (imports rclpy on first use)."""
        from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile,
                               ReliabilityPolicy)
        return QoSProfile(
            history=HistoryPolicy[self.history.upper()],
            depth=self.depth,
            reliability=ReliabilityPolicy[self.reliability.upper()],
            durability=DurabilityPolicy[self.durability.upper()],
        )


# Lockstep must never drop a tick, so sensor data is reliable despite its rate; the depth
# covers a controller that stalls for ~0.1 s of ticks.
SENSOR_QOS = QosSpec(reliability="reliable", durability="volatile", depth=100)
# A controller (or driver) that starts late still gets the command in force.
COMMAND_QOS = QosSpec(reliability="reliable", durability="transient_local", depth=10)
# History a sensor *writer* should keep (depth is not part of QoS matching, so this is a
# recommendation, not contract): a second of ticks, so that a reliable reader starved of CPU
# (a recorder on a loaded machine) catches up instead of losing the samples a KEEP_LAST writer
# drops first.
SENSOR_WRITER_DEPTH = 1000
# Writer history of the ~100 Hz estimate and truth topics: ten seconds, for the same reason
# (their contract depth of 100 is one second, and a recorder and a viz node now read them).
DIAGNOSTIC_WRITER_DEPTH = 1000
DIAGNOSTIC_QOS = QosSpec(reliability="reliable", durability="volatile", depth=100)
VIZ_QOS = QosSpec(reliability="reliable", durability="volatile", depth=10)
# Reliable so that a recorder gets every tick; a reliable writer also matches the
# best-effort, depth-1 ClockQoS that rclcpp/rclpy time sources subscribe with.
CLOCK_QOS = QosSpec(reliability="reliable", durability="volatile", depth=1)
# As robot_state_publisher: the description is latched for late joiners (RViz, Foxglove).
DESCRIPTION_QOS = QosSpec(reliability="reliable", durability="transient_local", depth=1)
# As tf2_ros.TransformBroadcaster (reliable, volatile, depth 100).
TF_QOS = QosSpec(reliability="reliable", durability="volatile", depth=100)
# As tf2_ros.StaticTransformBroadcaster (reliable, transient local, depth 1).
TF_STATIC_QOS = QosSpec(reliability="reliable", durability="transient_local", depth=1)


@dataclass(frozen=True)
class Topic:
    """One topic of the contract.

    Attributes
    ----------
    name : str
        Absolute topic name.
    ros_type : str
        ROS interface name, e.g. ``"sensor_msgs/msg/Imu"``.
    qos : QosSpec
        QoS every publisher and subscriber of the contract uses.
    rate_hz : float or None
        Default publishing rate; ``None`` for event-driven topics (one message per stride).
    frame_id : str
        ``header.frame_id`` of every message ("" when the type has no meaningful frame).
    direction : Direction
        Who publishes it and who may read it.
    child_frame_id : str
        ``child_frame_id`` for ``nav_msgs/Odometry`` topics, "" otherwise.
    """

    name: str
    ros_type: str
    qos: QosSpec
    rate_hz: float | None
    frame_id: str
    direction: Direction
    child_frame_id: str = ""

    @property
    def msg_module(self) -> str:
        """Python module holding the message class, e.g. ``"sensor_msgs.msg"``."""
        package, _, _ = self.ros_type.split("/")
        return f"{package}.msg"

    @property
    def msg_class_path(self) -> str:
        """Import path of the message class, e.g. ``"sensor_msgs.msg.Imu"``."""
        return f"{self.msg_module}.{self.ros_type.rsplit('/', 1)[1]}"

    def msg_class(self) -> type:
        """The message class (imports the ROS message package on first use)."""
        return getattr(importlib.import_module(self.msg_module),
                       self.ros_type.rsplit("/", 1)[1])


FOOT_FORCE = Topic("/monopod/foot_force", "geometry_msgs/msg/WrenchStamped", SENSOR_QOS,
                   SENSOR_RATE_HZ, FRAME_FOOT_SENSOR, Direction.SENSOR)
JOINT_STATES = Topic("/monopod/joint_states", "sensor_msgs/msg/JointState", SENSOR_QOS,
                     SENSOR_RATE_HZ, "", Direction.SENSOR)
IMU = Topic("/monopod/imu", "sensor_msgs/msg/Imu", SENSOR_QOS, SENSOR_RATE_HZ, FRAME_BASE,
            Direction.SENSOR)
STRIDE_COMMAND = Topic("/monopod/stride_command", "sensor_msgs/msg/JointState", COMMAND_QOS,
                       None, "", Direction.COMMAND)
STATE_ESTIMATE = Topic("/monopod/state_estimate", "nav_msgs/msg/Odometry", DIAGNOSTIC_QOS,
                       ESTIMATE_RATE_HZ, FRAME_ODOM, Direction.ESTIMATE, FRAME_BASE)
GROUND_TRUTH = Topic("/monopod/ground_truth", "nav_msgs/msg/Odometry", DIAGNOSTIC_QOS,
                     TRUTH_RATE_HZ, FRAME_ODOM, Direction.TRUTH, FRAME_BASE)
GROUND_TRUTH_TERRAIN = Topic("/monopod/ground_truth/terrain", "geometry_msgs/msg/Vector3Stamped",
                             DIAGNOSTIC_QOS, TRUTH_RATE_HZ, FRAME_ODOM, Direction.TRUTH)
# Soil truth (monopod_sim.soil_truth): the terrain once, latched; the footprints whenever one
# appears or deepens (the latest set latched). PointCloud2 with named float32 fields.
SOIL_TRUTH_QOS = QosSpec(reliability="reliable", durability="transient_local", depth=1)
SIM_TERRAIN = Topic("/monopod/sim/terrain", "sensor_msgs/msg/PointCloud2", SOIL_TRUTH_QOS, None,
                    FRAME_ODOM, Direction.TRUTH)
SIM_FOOTPRINTS = Topic("/monopod/sim/footprints", "sensor_msgs/msg/PointCloud2", SOIL_TRUTH_QOS,
                       None, FRAME_ODOM, Direction.TRUTH)
# The scene markers (monopod_viz.node, from the soil truth and the ground truth).
MARKERS = Topic("/monopod/markers", "visualization_msgs/msg/MarkerArray", VIZ_QOS,
                MARKER_RATE_HZ, FRAME_ODOM, Direction.VIZ)
CLOCK = Topic("/clock", "rosgraph_msgs/msg/Clock", CLOCK_QOS, SENSOR_RATE_HZ, "",
              Direction.CLOCK)
DIAGNOSTICS = Topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", DIAGNOSTIC_QOS, 1.0,
                    "", Direction.DIAGNOSTICS)
# Robot-side visualization (monopod_viz.node, any driver): the URDF, the transforms from the
# measured joint states and the estimated body state, and overlays from the measurements.
ROBOT_DESCRIPTION = Topic("/robot_description", "std_msgs/msg/String", DESCRIPTION_QOS, None,
                          "", Direction.VIZ)
TF = Topic("/tf", "tf2_msgs/msg/TFMessage", TF_QOS, ESTIMATE_RATE_HZ, FRAME_ODOM, Direction.VIZ)
# The URDF's fixed joints (foot -> foot_sensor), once, latched (robot_state_publisher's split).
TF_STATIC = Topic("/tf_static", "tf2_msgs/msg/TFMessage", TF_STATIC_QOS, None, FRAME_FOOT,
                  Direction.VIZ)
ROBOT_MARKERS = Topic("/monopod/robot_markers", "visualization_msgs/msg/MarkerArray", VIZ_QOS,
                      MARKER_RATE_HZ, FRAME_ODOM, Direction.VIZ)
# The controller's predicted touchdown point of the coming stride (x-MP eqs 18-23), one per
# stride, stamped with the decision tick; latched like the command it belongs to.
PREDICTED_TOUCHDOWN = Topic("/monopod/predicted_touchdown", "geometry_msgs/msg/PointStamped",
                            COMMAND_QOS, None, FRAME_ODOM, Direction.ESTIMATE)
# The soil under each footprint as the controller estimated it from its own sensors
# (monopod_control.soil_map): one sensor_msgs/PointCloud2 per footprint, one point, named
# float32 fields (SOIL_MAP_FIELDS), stamped with the liftoff tick that ended the stance.
SOIL_MAP = Topic("/monopod/soil_map", "sensor_msgs/msg/PointCloud2", COMMAND_QOS, None,
                 FRAME_ODOM, Direction.ESTIMATE)
SOIL_MAP_FIELDS: tuple[str, ...] = (
    "x", "y", "z", "k_g", "k_g_std", "soil_class", "sinkage_m", "sinkage_std_m", "lambda_r",
    "lambda_r_std", "friction_used", "friction_std", "slipped", "mu_lower_bound", "mu_c",
    "slope_rad", "slope_std_rad", "peak_force_N", "stance_s")
"""Point fields of ``/monopod/soil_map``: x, z the footprint in ``odom`` (y = 0: the robot
moves in the x-z plane), then the soil estimate (docs/contract.md)."""

# Not a robot topic (absent from ALL_TOPICS, never recorded): the recorder's progress, the
# stamp up to which it has written every sensor topic, so that a lockstep simulator also
# waits for the recorder (docs/bags.md, "Nothing lost").
RECORDER_PROGRESS = Topic("/monopod/recorder/progress", "builtin_interfaces/msg/Time",
                          QosSpec(reliability="reliable", durability="volatile", depth=10),
                          None, "", Direction.ESTIMATE)

SENSOR_TOPICS: tuple[Topic, ...] = (FOOT_FORCE, JOINT_STATES, IMU)
"""What a hardware driver must publish, once each per tick, with identical stamps."""
COMMAND_TOPICS: tuple[Topic, ...] = (STRIDE_COMMAND,)
"""What a hardware driver must subscribe to."""
ALL_TOPICS: tuple[Topic, ...] = (FOOT_FORCE, JOINT_STATES, IMU, STRIDE_COMMAND, STATE_ESTIMATE,
                                 GROUND_TRUTH, GROUND_TRUTH_TERRAIN, SIM_TERRAIN, SIM_FOOTPRINTS,
                                 MARKERS, CLOCK, DIAGNOSTICS,
                                 ROBOT_DESCRIPTION, TF, TF_STATIC, ROBOT_MARKERS,
                                 PREDICTED_TOUCHDOWN, SOIL_MAP)
BY_NAME: dict[str, Topic] = {t.name: t for t in ALL_TOPICS}
"""Topic lookup by name."""
