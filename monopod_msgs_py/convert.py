"""Conversions between the contract's plain data (:mod:`monopod_msgs_py.samples`) and ROS messages.

The only module of the contract that imports ROS message packages. Encodings (see also
``docs/contract.md``):

* **Time.** A float time ``t`` [s] maps to the nearest integer nanosecond,
  ``ns = round(t * 1e9)`` (one rounding of the product, ties to even), then
  ``sec, nanosec = divmod(ns, 10**9)`` so that ``nanosec`` is in ``[0, 1e9)`` also for
  negative times. Back, ``t = ns / 1e9`` (one correctly rounded division). A float survives
  ``float -> Time -> float`` bit-exactly when it is the double nearest to a whole number of
  nanoseconds over 1e9 -- true of tick times computed as ``ns / 1e9`` or ``k / rate`` with
  integer ``k`` and rate in Hz dividing 1e9 -- while ``|t| < 2**52`` ns (~52 days). Wall-clock
  stamps (~1.7e18 ns) do not fit a double to the nanosecond: use :func:`ns_to_time` and
  :func:`time_to_ns` for them.
* **Sensor tick.** One row of :data:`~monopod_msgs_py.samples.SENSOR_FIELDS` becomes three
  messages with the same stamp: ``WrenchStamped`` (force.z = axial, force.x = lateral, all
  else 0, frame ``foot_sensor``), ``JointState`` (``leg_angle`` [rad], ``leg_length`` [m];
  velocity in rad/s, m/s; effort = applied hip torque [N*m] and leg spring force [N]) and ``Imu`` (frame ``base_link``; specific force in
  ``linear_acceleration`` x / z, pitch rate in ``angular_velocity.y``; orientation not
  measured, so ``orientation_covariance[0] = -1`` per ``sensor_msgs/Imu``).
* **Stride command.** ``sensor_msgs/JointState`` with entries ``("leg_angle", "stride")``:
  ``position = [touchdown_angle, stride]``, ``velocity = [0, 0]`` (the flight servo's rate
  target), ``effort = [stance_torque, 0]``, stamp = decision time. ``"stride"`` is a bookkeeping entry whose position is the
  integer stride index (exact in a float64). Why: standard types only, so that a hardware
  driver needs no custom interface package (none can be built without colcon), every number
  is labeled by name for bag tools, and the header keeps its usual meaning.
* **No empty arrays.** Every ``JointState`` carries position, velocity and effort with one
  entry per name: rclpy (FastCDR) serializes an empty float64 sequence with alignment padding
  that strict CDR readers such as ``rosbags`` reject, which would make bags unreadable there.
* **State estimate / ground truth.** ``nav_msgs/Odometry``, ``odom`` -> ``base_link``;
  paper (x, y) -> ROS (x, z); identity orientation (the body does not pitch, so body axes are
  world axes and the twist is the world-frame velocity). The contact flag is not encoded: it
  follows from ``/monopod/foot_force`` and the contact rule.
* **Terrain truth.** ``geometry_msgs/Vector3Stamped`` in ``odom``: the unit surface normal
  under the foot, ``(-sin s, 0, cos s)`` for slope angle ``s`` (> 0 rising forward). A
  normal is a frame-correct geometric quantity, unlike a bare angle in a vector field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from monopod_msgs_py import sensor_registry, topics
from monopod_msgs_py.diagnostics import Status
from monopod_msgs_py.samples import (COL, N_SENSOR_FIELDS, SENSOR_FIELDS, StateEstimate,
                                     StrideCommand)

NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -2**31, 2**31 - 1
_JOINT_NAMES = list(topics.JOINT_NAMES)
_COMMAND_NAMES = list(topics.COMMAND_JOINT_NAMES)


# --- time -------------------------------------------------------------------------------------

def seconds_to_ns(t: float) -> int:
    """Nearest integer nanosecond of ``t`` [s]; raises ValueError for non-finite ``t``."""
    if not math.isfinite(t):
        raise ValueError(f"time must be finite, got {t!r}")
    return round(t * 1e9)


def ns_to_time(ns: int) -> Time:
    """``builtin_interfaces/Time`` of an integer nanosecond count (nanosec always >= 0)."""
    sec, nanosec = divmod(ns, NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f"time {ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def seconds_to_time(t: float) -> Time:
    """``builtin_interfaces/Time`` nearest to ``t`` [s] (see module docstring)."""
    return ns_to_time(seconds_to_ns(t))


def time_to_seconds(stamp: Time) -> float:
    """Float seconds of a ``builtin_interfaces/Time`` (see module docstring)."""
    return (stamp.sec * NS_PER_S + stamp.nanosec) / NS_PER_S


def clock_msg(t: float) -> Clock:
    """``rosgraph_msgs/Clock`` for sim time ``t`` [s]."""
    return Clock(clock=seconds_to_time(t))


# --- sensor tick ------------------------------------------------------------------------------

@dataclass(frozen=True)
class ImuCovariance:
    """Diagonal IMU noise variances (x, y, z) from the publisher's noise model.

    All zeros means "covariance unknown" (``sensor_msgs/Imu`` convention).

    Attributes
    ----------
    accel_variance : tuple of float
        Specific-force noise variance per axis [(m/s^2)^2].
    gyro_variance : tuple of float
        Angular-rate noise variance per axis [(rad/s)^2].
    """

    accel_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_variance: tuple[float, float, float] = (0.0, 0.0, 0.0)
    _accel: np.ndarray = field(init=False, repr=False, compare=False)
    _gyro: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        for name in ("accel_variance", "gyro_variance"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) and x >= 0.0 for x in v):
                raise ValueError(f"ImuCovariance.{name} needs 3 finite values >= 0, got {v!r}")
        # Built once: the 3x3 matrices are copied into every message at the tick rate.
        object.__setattr__(self, "_accel", np.diag(np.asarray(self.accel_variance, float)).ravel())
        object.__setattr__(self, "_gyro", np.diag(np.asarray(self.gyro_variance, float)).ravel())

    def layout_constants(self) -> dict[str, float]:
        """The covariance fields of a ``sensor_msgs/Imu`` as :mod:`sensor_registry` values."""
        return {f"{name}[{i}]": float(v) for name, cov in (
            ("angular_velocity_covariance", self._gyro),
            ("linear_acceleration_covariance", self._accel)) for i, v in enumerate(cov)}


_NO_IMU_COVARIANCE = ImuCovariance()
_ORIENTATION_UNKNOWN = np.zeros(9)
_ORIENTATION_UNKNOWN[0] = -1.0


def _set_field(msg: Any, path: str, value: float) -> None:
    """Set a registry field (``wrench.force.z``; arrays are set by the caller)."""
    *parents, last = path.split(".")
    for p in parents:
        msg = getattr(msg, p)
    setattr(msg, last, value)


def _get_field(msg: Any, path: str) -> float:
    """A registry field of a message; ``position[leg_angle]`` looks the entry up by name."""
    if path.endswith("]"):
        array, _, name = path[:-1].partition("[")
        if array in ("position", "velocity", "effort"):       # JointState, by entry name
            try:
                return getattr(msg, array)[msg.name.index(name)]
            except ValueError:
                raise ValueError(f"joint_states needs joints {_JOINT_NAMES}, got "
                                 f"{list(msg.name)}") from None
        return getattr(msg, array)[int(name)]
    for p in path.split("."):
        msg = getattr(msg, p)
    return msg


def _sensor_msg(sensor: sensor_registry.Sensor, ns: int, values: dict[str, float]) -> Any:
    msg = sensor.topic.msg_class()()
    msg.header.stamp = ns_to_time(ns)
    msg.header.frame_id = sensor.topic.frame_id
    if sensor.names:                      # JointState: one entry per name in each array
        msg.name = list(sensor.names)
        arrays = {a: [0.0] * len(sensor.names) for a in ("position", "velocity", "effort")}
        for c in (*sensor.columns, *sensor.extras):
            array, _, name = c.field[:-1].partition("[")
            arrays[array][sensor.names.index(name)] = values[c.name]
        for array, entries in arrays.items():
            setattr(msg, array, entries)
    else:
        for c in (*sensor.columns, *sensor.extras):
            _set_field(msg, c.field, values[c.name])
    return msg


def tick_to_msgs(row: np.ndarray, effort: tuple[float, float],
                 imu_covariance: ImuCovariance = _NO_IMU_COVARIANCE) -> tuple[Any, ...]:
    """The sensor messages of one tick, one per :data:`sensor_registry.SENSORS` entry.

    The message-object path (tests, tools, a reference for the raw encoders): the nodes
    publish :class:`sensor_registry.TickEncoder`'s bytes, which deserialize to the same
    messages.

    Parameters
    ----------
    row : numpy.ndarray
        One sensor tick, columns :data:`~monopod_msgs_py.samples.SENSOR_FIELDS`.
    effort : tuple of float
        The :data:`sensor_registry.EXTRAS` values: (applied hip torque [N*m], leg spring
        force [N]) for ``JointState.effort``.
    imu_covariance : ImuCovariance
        Noise variances for the IMU covariance fields.

    Returns
    -------
    (WrenchStamped, JointState, Imu)
        Messages for ``/monopod/foot_force``, ``/monopod/joint_states``, ``/monopod/imu``.
    """
    if row.shape[-1] < N_SENSOR_FIELDS:
        raise ValueError(f"sensor tick needs {N_SENSOR_FIELDS} columns, got shape {row.shape}")
    values = dict(zip(SENSOR_FIELDS, row[:N_SENSOR_FIELDS].tolist()))
    values.update(zip(sensor_registry.EXTRAS, (float(e) for e in effort)))
    ns = seconds_to_ns(values["t"])
    msgs = tuple(_sensor_msg(s, ns, values) for s in sensor_registry.SENSORS)
    for msg in msgs:
        if isinstance(msg, Imu):
            msg.orientation_covariance = _ORIENTATION_UNKNOWN.copy()
            msg.angular_velocity_covariance = imu_covariance._gyro.copy()
            msg.linear_acceleration_covariance = imu_covariance._accel.copy()
    return msgs


def sensor_values(sensor: sensor_registry.Sensor, msg: Any) -> tuple[int, tuple[float, ...]]:
    """(stamp [ns], the sensor's column values in registry order) of one sensor message of
    any layout (joints looked up by name); ValueError if malformed."""
    if sensor.names:
        n = len(msg.name)
        if len(msg.position) != n or len(msg.velocity) != n:
            raise ValueError("joint_states needs one position and one velocity per joint name")
    return time_to_ns(msg.header.stamp), tuple(float(_get_field(msg, f)) for f in sensor.fields)


def msgs_to_tick(*msgs: Any, out: np.ndarray | None = None) -> np.ndarray:
    """One sensor tick row from the messages of a tick (inverse of :func:`tick_to_msgs`).

    Parameters
    ----------
    *msgs : messages
        One per :data:`sensor_registry.SENSORS` entry, in its order; their stamps must be
        identical.
    out : numpy.ndarray, optional
        Row to fill in place (avoids an allocation per tick).

    Returns
    -------
    numpy.ndarray
        The filled row, shape ``(N_SENSOR_FIELDS,)``.
    """
    if len(msgs) != len(sensor_registry.SENSORS):
        raise ValueError(f"a sensor tick has {len(sensor_registry.SENSORS)} messages, got "
                         f"{len(msgs)}")
    decoded = [sensor_values(s, m) for s, m in zip(sensor_registry.SENSORS, msgs)]
    ns = decoded[0][0]
    if any(d[0] != ns for d in decoded):
        raise ValueError("sensor messages of one tick must share a stamp, got " + ", ".join(
            f"{s.key} {d[0]} ns" for s, d in zip(sensor_registry.SENSORS, decoded)))
    row = np.empty(N_SENSOR_FIELDS) if out is None else out
    row[COL["t"]] = ns / NS_PER_S
    for s, (_, values) in zip(sensor_registry.SENSORS, decoded):
        for name, value in zip(s.column_names, values):
            row[COL[name]] = value
    return row


# --- stride command ---------------------------------------------------------------------------

def command_to_msg(cmd: StrideCommand) -> JointState:
    """``/monopod/stride_command`` message of a stride command (see module docstring)."""
    msg = JointState()
    msg.header.stamp = seconds_to_time(cmd.t)
    msg.name = _COMMAND_NAMES
    msg.position = [float(cmd.touchdown_angle), float(cmd.stride)]
    msg.velocity = [0.0, 0.0]
    msg.effort = [float(cmd.stance_torque), 0.0]
    return msg


def msg_to_command(msg: JointState) -> StrideCommand:
    """Stride command of a ``/monopod/stride_command`` message; ValueError if malformed."""
    try:
        i_leg, i_stride = msg.name.index(_COMMAND_NAMES[0]), msg.name.index(_COMMAND_NAMES[1])
    except ValueError:
        raise ValueError(f"stride_command needs entries {_COMMAND_NAMES}, got {msg.name}") from None
    if len(msg.position) != len(msg.name) or len(msg.effort) != len(msg.name):
        raise ValueError("stride_command needs one position and one effort per name")
    stride = msg.position[i_stride]
    if not (stride >= 0 and stride == int(stride)):
        raise ValueError(f"stride_command stride index must be a whole number >= 0, got {stride}")
    return StrideCommand(t=time_to_seconds(msg.header.stamp), stride=int(stride),
                         touchdown_angle=msg.position[i_leg], stance_torque=msg.effort[i_leg])


# --- body state -------------------------------------------------------------------------------

def body_state_to_odometry(t: float, x: float, y: float, vx: float, vy: float) -> Odometry:
    """``nav_msgs/Odometry`` (``odom`` -> ``base_link``) of a planar body state.

    Paper coordinates (x forward, y up) map to ROS (x, z).
    """
    msg = Odometry()
    msg.header.stamp = seconds_to_time(t)
    msg.header.frame_id = topics.FRAME_ODOM
    msg.child_frame_id = topics.FRAME_BASE
    msg.pose.pose.position.x = float(x)
    msg.pose.pose.position.z = float(y)
    msg.twist.twist.linear.x = float(vx)
    msg.twist.twist.linear.z = float(vy)
    return msg


def estimate_to_odometry(est: StateEstimate) -> Odometry:
    """``/monopod/state_estimate`` message (the contact flag is not encoded)."""
    return body_state_to_odometry(est.t, est.x, est.y, est.vx, est.vy)


def odometry_to_estimate(msg: Odometry, in_contact: bool) -> StateEstimate:
    """State estimate of an odometry message; ``in_contact`` comes from the contact rule."""
    return StateEstimate(t=time_to_seconds(msg.header.stamp),
                         x=msg.pose.pose.position.x, y=msg.pose.pose.position.z,
                         vx=msg.twist.twist.linear.x, vy=msg.twist.twist.linear.z,
                         in_contact=bool(in_contact))


# --- terrain truth ----------------------------------------------------------------------------

def terrain_to_msg(t: float, slope_rad: float) -> Vector3Stamped:
    """``/monopod/ground_truth/terrain``: unit surface normal for slope ``slope_rad``."""
    msg = Vector3Stamped()
    msg.header.stamp = seconds_to_time(t)
    msg.header.frame_id = topics.FRAME_ODOM
    msg.vector.x = -math.sin(slope_rad)
    msg.vector.z = math.cos(slope_rad)
    return msg


def msg_to_terrain(msg: Vector3Stamped) -> tuple[float, float]:
    """(time [s], slope [rad]) of a terrain message (slope to within a few ulp)."""
    return time_to_seconds(msg.header.stamp), math.atan2(-msg.vector.x, msg.vector.z)


# --- diagnostics ------------------------------------------------------------------------------

def diagnostics_to_msg(stamp_ns: int, statuses: list[Status]) -> DiagnosticArray:
    """``/diagnostics`` message of a node's statuses (:mod:`monopod_msgs_py.diagnostics`)."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.status = [DiagnosticStatus(level=bytes([int(s.level)]), name=s.name, message=s.message,
                                   hardware_id=s.hardware_id,
                                   values=[KeyValue(key=k, value=v) for k, v in s.key_values()])
                  for s in statuses]
    return msg
