"""Decode the contract's sensor messages straight from their CDR bytes (no rclpy).

Replaying a bag through the controller core is bounded by decoding: rclpy's
``deserialize_message`` costs 60-110 us per sensor message here, an order of magnitude more
than the controller's batched work per tick. These readers pull out only the fields a sensor
tick needs (:func:`monopod_msgs_py.convert.msgs_to_tick` is the reference they are tested
against) with ``struct`` at offsets computed from each message's strings, so they accept any
``frame_id`` and joint order.

Layout (plain CDR, XCDR1): a 4-byte encapsulation header (byte 1 = 1 for little endian), then
the fields with alignment counted from the end of that header: ``Header`` = int32 sec, uint32
nanosec, string frame_id (uint32 length incl. the NUL, bytes); sequences = uint32 count then
the elements; float64 aligned to 8.
"""
from __future__ import annotations

import struct

from monopod_msgs_py import topics

ENCAPSULATION = 4
_STAMP = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}
_HEADER = {True: struct.Struct("<iII"), False: struct.Struct(">iII")}
_U32 = {True: struct.Struct("<I"), False: struct.Struct(">I")}
_F64 = {True: "<", False: ">"}
_JOINTS = tuple(name.encode() for name in topics.JOINT_NAMES)


class CdrError(ValueError):
    """Bytes that are not the expected message."""


def _align(offset: int, n: int) -> int:
    # Alignment is relative to the start of the payload, after the encapsulation header.
    return offset + (-(offset - ENCAPSULATION) % n)


def _header(data: bytes) -> tuple[bool, int, int]:
    """(little endian, stamp [ns], offset after frame_id)."""
    if len(data) < ENCAPSULATION + 12:
        raise CdrError(f"{len(data)} bytes is too short for a stamped message")
    le = data[1] == 1
    sec, nanosec, length = _HEADER[le].unpack_from(data, ENCAPSULATION)
    return le, sec * 1_000_000_000 + nanosec, ENCAPSULATION + 12 + length


def stamp_ns(data: bytes) -> int:
    """Leading ``builtin_interfaces/Time`` of a CDR message (own or its header's) [ns]."""
    sec, nanosec = _STAMP[data[1] == 1].unpack_from(data, ENCAPSULATION)
    return sec * 1_000_000_000 + nanosec


def _doubles(data: bytes, le: bool, offset: int, n: int) -> tuple[float, ...]:
    offset = _align(offset, 8)
    return struct.unpack_from(f"{_F64[le]}{n}d", data, offset)


def wrench(data: bytes) -> tuple[int, float, float]:
    """``geometry_msgs/WrenchStamped``: (stamp [ns], force.z = axial, force.x = lateral)."""
    le, ns, end = _header(data)
    fx, _, fz = _doubles(data, le, end, 3)
    return ns, fz, fx


def imu(data: bytes) -> tuple[int, float, float, float]:
    """``sensor_msgs/Imu``: (stamp [ns], accel x, accel z, gyro y)."""
    le, ns, end = _header(data)
    # orientation (4), its covariance (9), angular_velocity (3), covariance (9),
    # linear_acceleration (3): 28 contiguous float64 after the header.
    values = _doubles(data, le, end, 28)
    return ns, values[25], values[27], values[14]


def _sequence(data: bytes, le: bool, offset: int) -> tuple[tuple[float, ...], int]:
    offset = _align(offset, 4)
    (count,) = _U32[le].unpack_from(data, offset)
    offset += 4
    if count == 0:
        return (), offset
    values = _doubles(data, le, offset, count)
    return values, _align(offset, 8) + 8 * count


def joint_states(data: bytes) -> tuple[int, float, float, float, float]:
    """``sensor_msgs/JointState`` of the contract: (stamp [ns], leg angle, leg length,
    their rates), looked up by joint name."""
    le, ns, offset = _header(data)
    offset = _align(offset, 4)
    (count,) = _U32[le].unpack_from(data, offset)
    offset += 4
    names = []
    for _ in range(count):
        offset = _align(offset, 4)
        (length,) = _U32[le].unpack_from(data, offset)
        names.append(data[offset + 4:offset + 3 + length])   # without the NUL
        offset += 4 + length
    try:
        ia, il = names.index(_JOINTS[0]), names.index(_JOINTS[1])
    except ValueError:
        raise CdrError(f"joint_states needs joints {topics.JOINT_NAMES}, got "
                       f"{[n.decode(errors='replace') for n in names]}") from None
    position, offset = _sequence(data, le, offset)
    velocity, _ = _sequence(data, le, offset)
    if len(position) != count or len(velocity) != count:
        raise CdrError("joint_states needs one position and one velocity per joint name")
    return ns, position[ia], position[il], velocity[ia], velocity[il]
