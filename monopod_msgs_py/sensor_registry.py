"""The sensor registry: one entry per sensor of the contract, read by every producer and reader.

Each :class:`Sensor` names its topic (:mod:`monopod_msgs_py.topics`), the sensor-tick columns
it carries (:class:`Column`: name, unit, message field), the values its messages carry that
are not tick columns (``extras``: the joint efforts) and its **fixed CDR layout**
(:class:`CdrLayout`): the byte offset of every field of the serialized message, given the
fixed ``frame_id`` and joint-name strings the contract uses. The sensor-tick columns
(:data:`monopod_msgs_py.samples.SENSOR_FIELDS`) are ``t`` (the shared stamp) followed by the
columns of the sensors in registry order; the engine's output slots, the message
conversions (:mod:`monopod_msgs_py.convert`), the nodes' raw publishers and subscribers, the
bag replay and the hardware interface's :class:`~monopod_hardware.interface.Reading` all
read this table. Adding a sensor = one entry here plus its producer (the engine's
``sample_sensors`` or a driver's ``read``).

Fixed layout (docs/contract.md, "Wire layout"): plain little-endian CDR (XCDR1) as rclpy and
FastDDS write it, a 4-byte encapsulation header ``00 01 00 00``, alignment counted from the
end of that header. A raw writer copies :attr:`CdrLayout.template` and stores the values at
their offsets (one ``struct.pack``, :class:`TickEncoder`); a raw reader first checks
:meth:`CdrLayout.matches` (length, encapsulation, string lengths and contents, sequence
counts: every byte that is neither a value nor padding) and falls back to a full decode of
any other message (another ``frame_id``, another joint order, big endian): the wire carries
ordinary ``WrenchStamped``, ``JointState`` and ``Imu`` either way.

No ROS import: numpy and struct only.
"""
from __future__ import annotations

import math
import operator
import struct
from dataclasses import dataclass, field

import numpy as np

from monopod_msgs_py import topics

ENCAPSULATION = b"\x00\x01\x00\x00"
"""CDR little endian, no options (what rclpy/FastDDS write)."""
_ENC = len(ENCAPSULATION)


# --- fixed CDR layouts -------------------------------------------------------------------------

@dataclass(frozen=True)
class CdrLayout:
    """Byte layout of one message type with fixed strings.

    Attributes
    ----------
    ros_type : str
        ROS interface name.
    size : int
        Bytes of the serialized message, encapsulation header included.
    offsets : dict of str to (int, str)
        Value field (dotted path, ``position[leg_angle]`` for a named array entry) -> (byte
        offset from the start of the serialized message, struct code ``d``, ``i`` or ``I``).
    template : bytes
        A serialized message with every value 0 (but the ``constants``) and the fixed strings.
    fixed : tuple of (int, int)
        Byte ranges ``[start, end)`` a message must share with the template to have this
        layout (string lengths and contents, sequence counts, the encapsulation header);
        values and padding are not compared.
    """

    ros_type: str
    size: int
    offsets: dict[str, tuple[int, str]]
    template: bytes
    fixed: tuple[tuple[int, int], ...]
    whole: struct.Struct = field(init=False, repr=False, compare=False)
    """One struct of the whole message: a value per field, ``Ns`` per fixed range, ``Nx``
    per padding byte run (so ``whole.unpack`` also checks the length)."""
    items: tuple[tuple[str, str | bytes], ...] = field(init=False, repr=False, compare=False)
    """The items of :attr:`whole` in order: ("value", field name) or ("fixed", bytes)."""

    def __post_init__(self) -> None:
        cuts = [(o, o + struct.calcsize("<" + c), ("value", n, c))
                for n, (o, c) in self.offsets.items()]
        cuts += [(a, b, ("fixed", self.template[a:b], f"{b - a}s")) for a, b in self.fixed]
        cuts.sort()
        fmt, items, at = "<", [], 0
        for start, end, (kind, what, code) in cuts:
            if start < at:
                raise ValueError(f"{self.ros_type}: overlapping fields at byte {start}")
            if start > at:
                fmt += f"{start - at}x"
            fmt += code
            items.append((kind, what))
            at = end
        if at < self.size:
            fmt += f"{self.size - at}x"
        whole = struct.Struct(fmt)
        if whole.size != self.size:
            raise ValueError(f"{self.ros_type}: layout of {whole.size} bytes, not {self.size}")
        object.__setattr__(self, "whole", whole)
        object.__setattr__(self, "items", tuple(items))

    def matches(self, data: bytes) -> bool:
        """Whether ``data`` is a message of exactly this layout."""
        if len(data) != self.size:
            return False
        values = self.whole.unpack(data)
        return all(v == what for v, (kind, what) in zip(values, self.items) if kind == "fixed")


class _LayoutBuilder:
    """Lays out a CDR message field by field, as FastCDR serializes it."""

    def __init__(self, ros_type: str) -> None:
        self.ros_type = ros_type
        self.buf = bytearray(ENCAPSULATION)
        self.offsets: dict[str, tuple[int, str]] = {}
        self.fixed: list[tuple[int, int]] = [(0, 2)]     # bytes 2-3: options, not compared

    def _align(self, n: int) -> None:
        self.buf += b"\x00" * (-(len(self.buf) - _ENC) % n)

    def _fixed(self, start: int) -> None:
        a, b = start, len(self.buf)
        if self.fixed and self.fixed[-1][1] == a:
            self.fixed[-1] = (self.fixed[-1][0], b)
        else:
            self.fixed.append((a, b))

    def value(self, name: str, code: str) -> None:
        size = struct.calcsize("<" + code)
        self._align(size)
        self.offsets[name] = (len(self.buf), code)
        self.buf += b"\x00" * size

    def doubles(self, prefix: str, names: tuple[str, ...]) -> None:
        for n in names:
            self.value(f"{prefix}{n}", "d")

    def count(self, n: int) -> None:
        self._align(4)
        start = len(self.buf)
        self.buf += struct.pack("<I", n)
        self._fixed(start)

    def string(self, text: str) -> None:
        self._align(4)
        start = len(self.buf)
        raw = text.encode() + b"\x00"
        self.buf += struct.pack("<I", len(raw)) + raw
        self._fixed(start)

    def header(self, frame_id: str) -> None:
        self.value("header.stamp.sec", "i")
        self.value("header.stamp.nanosec", "I")
        self.string(frame_id)

    def vector3(self, prefix: str) -> None:
        self.doubles(prefix + ".", ("x", "y", "z"))

    def build(self, constants: dict[str, float] | None = None) -> CdrLayout:
        buf = bytearray(self.buf)
        for name, value in (constants or {}).items():
            offset, code = self.offsets[name]
            struct.pack_into("<" + code, buf, offset, value)
        return CdrLayout(self.ros_type, len(buf), dict(self.offsets), bytes(buf),
                         tuple(self.fixed))


def wrench_stamped_layout(frame_id: str) -> CdrLayout:
    """``geometry_msgs/WrenchStamped`` with ``header.frame_id = frame_id``."""
    b = _LayoutBuilder("geometry_msgs/msg/WrenchStamped")
    b.header(frame_id)
    b.vector3("wrench.force")
    b.vector3("wrench.torque")
    return b.build()


def joint_state_layout(names: tuple[str, ...], frame_id: str = "") -> CdrLayout:
    """``sensor_msgs/JointState`` with these joint names, one position, velocity and effort
    each (fields ``position[<name>]``, ...)."""
    b = _LayoutBuilder("sensor_msgs/msg/JointState")
    b.header(frame_id)
    b.count(len(names))
    for n in names:
        b.string(n)
    for array in ("position", "velocity", "effort"):
        b.count(len(names))
        for n in names:
            b.value(f"{array}[{n}]", "d")
    return b.build()


IMU_COVARIANCES = ("orientation_covariance", "angular_velocity_covariance",
                   "linear_acceleration_covariance")


def imu_layout(frame_id: str) -> CdrLayout:
    """``sensor_msgs/Imu`` with ``header.frame_id = frame_id``; orientation unknown
    (``orientation_covariance[0] = -1`` in the template, the quaternion the message's
    default identity)."""
    b = _LayoutBuilder("sensor_msgs/msg/Imu")
    b.header(frame_id)
    b.doubles("orientation.", ("x", "y", "z", "w"))
    b.doubles(IMU_COVARIANCES[0], tuple(f"[{i}]" for i in range(9)))
    b.vector3("angular_velocity")
    b.doubles(IMU_COVARIANCES[1], tuple(f"[{i}]" for i in range(9)))
    b.vector3("linear_acceleration")
    b.doubles(IMU_COVARIANCES[2], tuple(f"[{i}]" for i in range(9)))
    return b.build({"orientation.w": 1.0, "orientation_covariance[0]": -1.0})


def time_layout() -> CdrLayout:
    """``builtin_interfaces/Time`` (the recorder's progress) and ``rosgraph_msgs/Clock``
    (fields ``sec``, ``nanosec``)."""
    b = _LayoutBuilder("builtin_interfaces/msg/Time")
    b.value("sec", "i")
    b.value("nanosec", "I")
    return b.build()


# --- the sensors -------------------------------------------------------------------------------

@dataclass(frozen=True)
class Column:
    """One value of a sensor message.

    Attributes
    ----------
    name : str
        Sensor-tick column (:data:`monopod_msgs_py.samples.SENSOR_FIELDS`), or the name of an
        extra value.
    unit : str
        SI unit.
    field : str
        Message field it is carried in (a :attr:`CdrLayout.offsets` key).
    description : str
        What it measures (frames: :mod:`monopod_msgs_py.samples`).
    """

    name: str
    unit: str
    field: str
    description: str


@dataclass(frozen=True)
class Sensor:
    """One sensor of the contract: a topic, the tick columns it carries, its fixed layout.

    Attributes
    ----------
    key : str
        Short name (the topic's last part).
    topic : topics.Topic
        The contract topic (name, type, QoS, frame).
    columns : tuple of Column
        Sensor-tick columns, in tick order.
    layout : CdrLayout
        The fixed wire layout.
    extras : tuple of Column
        Values the producer supplies that are not tick columns (none by default).
    names : tuple of str
        Entry names of a ``JointState`` sensor.
    """

    key: str
    topic: topics.Topic
    columns: tuple[Column, ...]
    layout: CdrLayout
    extras: tuple[Column, ...] = ()
    names: tuple[str, ...] = ()
    """Entry names of a ``JointState`` sensor (fields ``position[<name>]``, ...)."""

    def __post_init__(self) -> None:
        if self.layout.ros_type != self.topic.ros_type:
            raise ValueError(f"sensor {self.key}: layout {self.layout.ros_type} for a "
                             f"{self.topic.ros_type} topic")
        for c in (*self.columns, *self.extras):
            if c.field not in self.layout.offsets:
                raise ValueError(f"sensor {self.key}: no field {c.field} in its layout")

    @property
    def column_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.columns)

    @property
    def fields(self) -> tuple[str, ...]:
        """Message fields of the columns, in tick order."""
        return tuple(c.field for c in self.columns)


_J_ANGLE, _J_LENGTH = topics.JOINT_NAMES

SENSORS: tuple[Sensor, ...] = (
    Sensor("foot_force", topics.FOOT_FORCE, (
        Column("force_axial", "N", "wrench.force.z",
               "ground force on the foot along the leg (sensor +z), compressive > 0"),
        Column("force_lateral", "N", "wrench.force.x",
               "ground force perpendicular to the leg (sensor +x)")),
        wrench_stamped_layout(topics.FOOT_FORCE.frame_id)),
    Sensor("joint_states", topics.JOINT_STATES, (
        Column("leg_angle", "rad", f"position[{_J_ANGLE}]", "gamma, from the downward "
               "vertical, > 0 with the foot ahead of the hip"),
        Column("leg_length", "m", f"position[{_J_LENGTH}]", "hip to foot"),
        Column("leg_angle_rate", "rad/s", f"velocity[{_J_ANGLE}]", "d gamma / dt"),
        Column("leg_length_rate", "m/s", f"velocity[{_J_LENGTH}]", "dl / dt")),
        joint_state_layout(topics.JOINT_NAMES, topics.JOINT_STATES.frame_id),
        extras=(Column("hip_torque", "N m", f"effort[{_J_ANGLE}]",
                       "hip torque held over the interval ending at the tick"),
                Column("spring_force", "N", f"effort[{_J_LENGTH}]",
                       "leg spring force, compression > 0")),
        names=topics.JOINT_NAMES),
    Sensor("imu", topics.IMU, (
        Column("accel_x", "m/s^2", "linear_acceleration.x", "specific force, forward"),
        Column("accel_z", "m/s^2", "linear_acceleration.z", "specific force, up"),
        Column("gyro_y", "rad/s", "angular_velocity.y", "pitch rate about ROS +y")),
        imu_layout(topics.IMU.frame_id)),
)
"""Every sensor, in tick-column order; one message of each per tick, all with one stamp."""

BY_TOPIC: dict[str, Sensor] = {s.topic.name: s for s in SENSORS}
TICK_COLUMNS: tuple[str, ...] = ("t", *(c.name for s in SENSORS for c in s.columns))
"""Sensor-tick columns: the stamp [s], then each sensor's columns
(:data:`monopod_msgs_py.samples.SENSOR_FIELDS` is this)."""
EXTRAS: tuple[str, ...] = tuple(c.name for s in SENSORS for c in s.extras)
"""Values a producer supplies per tick besides the tick row (:func:`TickEncoder.encode`)."""
DRIVER_EXTRAS: tuple[str, ...] = ("hip_torque",)
"""Extras the driver law supplies (the torque it held), not the robot's sensors."""
HARDWARE_VALUES: tuple[str, ...] = (*TICK_COLUMNS[1:],
                                    *(e for e in EXTRAS if e not in DRIVER_EXTRAS))
"""What a robot's ``read`` returns per tick (:class:`monopod_hardware.interface.Reading`)."""
UNITS: dict[str, str] = {"t": "s", **{c.name: c.unit for s in SENSORS
                                      for c in (*s.columns, *s.extras)}}
"""SI unit of every tick column and extra value."""
COMPLETE_MASK = (1 << len(SENSORS)) - 1
"""Bit mask of a tick that has a message of every sensor (bit i = ``SENSORS[i]``)."""
TIME = time_layout()
_STAMP = struct.Struct("<iI")
NS_PER_S = 1_000_000_000

if tuple(s.topic for s in SENSORS) != topics.SENSOR_TOPICS:
    raise ValueError("sensor registry: its topics differ from topics.SENSOR_TOPICS")
if len(set(TICK_COLUMNS)) != len(TICK_COLUMNS):
    raise ValueError(f"sensor registry: duplicate tick columns in {TICK_COLUMNS}")


def stamp_ns(data: bytes) -> int:
    """Stamp [ns] of a little-endian serialized stamped message (its first field)."""
    sec, nanosec = _STAMP.unpack_from(data, _ENC)
    return sec * NS_PER_S + nanosec


def time_bytes(ns: int) -> bytes:
    """Serialized ``builtin_interfaces/Time`` / ``rosgraph_msgs/Clock`` of ``ns``."""
    sec, nanosec = divmod(ns, NS_PER_S)
    return ENCAPSULATION + _STAMP.pack(sec, nanosec)


# --- raw encoding and decoding -----------------------------------------------------------------

def _getter(indices: list[int]):
    """itemgetter that always returns a tuple."""
    if len(indices) == 1:
        i = indices[0]
        return lambda values: (values[i],)
    return operator.itemgetter(*indices)


class MessagePacker:
    """Serialized messages of one fixed layout from their values (one ``struct.pack``).

    Parameters
    ----------
    layout : CdrLayout
        The layout.
    fields : tuple of str
        Value fields set per message, in the order :meth:`pack` takes them.
    constants : dict of str to float
        Other fields' values in every message (default: the template's).
    """

    def __init__(self, layout: CdrLayout, fields: tuple[str, ...],
                 constants: dict[str, float] | None = None) -> None:
        self.layout = layout
        self.fields = fields
        template = layout.whole.unpack(layout.template)
        position = {what: i for i, (kind, what) in enumerate(layout.items) if kind == "value"}
        self._args = list(template)
        for name, value in (constants or {}).items():
            self._args[position[name]] = value
        self._slots = [position[f] for f in fields]
        self._pack = layout.whole.pack

    def pack(self, *values: float) -> bytes:
        """The serialized message with ``values`` for :attr:`fields`."""
        args = self._args
        for slot, value in zip(self._slots, values):
            args[slot] = value
        return self._pack(*args)


_STAMP_FIELDS = ("header.stamp.sec", "header.stamp.nanosec")


class TickEncoder:
    """Serialized sensor messages of ticks (one ``struct.pack`` per message, no message
    objects), byte for byte the fixed layouts of :data:`SENSORS`.

    Parameters
    ----------
    constants : dict of str to dict of str to float
        Per sensor key, fixed field values of every message (the IMU covariances).
    """

    def __init__(self, constants: dict[str, dict[str, float]] | None = None) -> None:
        cols = {name: i for i, name in enumerate(TICK_COLUMNS)}
        self._sensors = []
        for s in SENSORS:
            packer = MessagePacker(s.layout, (*_STAMP_FIELDS, *s.fields,
                                              *(c.field for c in s.extras)),
                                   (constants or {}).get(s.key))
            self._sensors.append((packer.pack, [cols[c.name] for c in s.columns],
                                  [EXTRAS.index(c.name) for c in s.extras]))

    def encode(self, row: np.ndarray | list[float], extras: tuple[float, ...] = (),
               stamp_ns: int | None = None) -> list[bytes]:
        """The serialized messages of one tick, in :data:`SENSORS` order.

        Parameters
        ----------
        row : numpy.ndarray or list of float
            One sensor tick, columns :data:`TICK_COLUMNS`.
        extras : tuple of float
            :data:`EXTRAS` values (0 when omitted).
        stamp_ns : int, optional
            The stamp [ns]; default the nearest nanosecond of the row's ``t``
            (:func:`monopod_msgs_py.convert.seconds_to_ns`).
        """
        values = row.tolist() if isinstance(row, np.ndarray) else row
        if len(values) < len(TICK_COLUMNS):
            raise ValueError(f"a sensor tick needs {len(TICK_COLUMNS)} columns, got "
                             f"{len(values)}")
        if stamp_ns is None:
            t = values[0]
            if not math.isfinite(t):
                raise ValueError(f"time must be finite, got {t!r}")
            stamp_ns = round(t * 1e9)
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        extra = tuple(extras) + (0.0,) * (len(EXTRAS) - len(extras))
        return [pack(sec, nanosec, *[values[c] for c in cols], *[extra[e] for e in ex])
                for pack, cols, ex in self._sensors]


class SensorDecoder:
    """Tick columns of one sensor's serialized messages of the fixed layout.

    :meth:`decode_into` returns the stamp and writes the sensor's columns into a tick row,
    or returns None when the message has another layout (the caller decodes it in full:
    :func:`monopod_msgs_py.convert.sensor_values`).
    """

    def __init__(self, sensor: Sensor) -> None:
        self.sensor = sensor
        layout = self.layout = sensor.layout
        self._size = layout.size
        self._unpack = layout.whole.unpack
        fixed = [i for i, (kind, _) in enumerate(layout.items) if kind == "fixed"]
        self._fixed = _getter(fixed)
        self._want = tuple(layout.items[i][1] for i in fixed)
        position = {what: i for i, (kind, what) in enumerate(layout.items) if kind == "value"}
        self._values = _getter([position[f] for f in (*_STAMP_FIELDS, *sensor.fields)])
        cols = {name: i for i, name in enumerate(TICK_COLUMNS)}
        self._cols = [cols[c.name] for c in sensor.columns]

    def values(self, data: bytes) -> tuple | None:
        """(sec, nanosec, column values...) of a message of this layout, else None."""
        if len(data) != self._size:
            return None
        items = self._unpack(data)
        if self._fixed(items) != self._want:
            return None
        return self._values(items)

    def decode_into(self, data: bytes, row: np.ndarray) -> int | None:
        """Stamp [ns] after writing the columns into ``row``; None if not this layout."""
        values = self.values(data)
        if values is None:
            return None
        sec, nanosec, *columns = values
        for col, value in zip(self._cols, columns):
            row[col] = value
        return sec * NS_PER_S + nanosec

    def decode(self, data: bytes) -> tuple[int, tuple[float, ...]] | None:
        """(stamp [ns], column values in :attr:`Sensor.columns` order), None if another
        layout."""
        values = self.values(data)
        if values is None:
            return None
        return values[0] * NS_PER_S + values[1], tuple(values[2:])


DECODERS: tuple[SensorDecoder, ...] = tuple(SensorDecoder(s) for s in SENSORS)
"""One :class:`SensorDecoder` per sensor, in registry order."""
DECODER_BY_TOPIC: dict[str, SensorDecoder] = {d.sensor.topic.name: d for d in DECODERS}
