"""Which time a bag logs a message at: its header stamp, read from the CDR bytes.

Foxglove's timeline and ``ros2 bag play`` run on MCAP ``log_time``. Logging the recorder's
wall-clock receive time put signals of one instant seconds apart in a viewer (the 1 kHz sensor
topics lag a loaded recorder), so the recorder logs the header stamp -- sim time on a
simulator graph -- and keeps the receive time as ``publish_time``.
"""
from __future__ import annotations

import importlib
import struct
import time
from typing import Callable

_STAMP_TYPES = ("std_msgs/Header", "builtin_interfaces/Time")
_ENCAPSULATION = 4
_LE = {True: struct.Struct("<iI"), False: struct.Struct(">iI")}
_COUNT = {True: struct.Struct("<I"), False: struct.Struct(">I")}


def _leading(data: bytes, offset: int) -> int:
    sec, nanosec = _LE[data[1] == 1].unpack_from(data, offset)
    return sec * 1_000_000_000 + nanosec


def stamped_first(data: bytes) -> int:
    """Stamp of a message whose first field is a ``Header`` or a ``Time`` [ns]."""
    return _leading(data, _ENCAPSULATION)


def stamped_sequence_first(data: bytes) -> int | None:
    """Stamp of the first element of a message that is a sequence of stamped messages
    (``MarkerArray``, ``TFMessage``); None when the sequence is empty."""
    (count,) = _COUNT[data[1] == 1].unpack_from(data, _ENCAPSULATION)
    return _leading(data, _ENCAPSULATION + 4) if count else None


def _first_type(msg_class: type) -> str:
    return next(iter(msg_class.get_fields_and_field_types().values()))


def stamp_reader(msg_class: type) -> Callable[[bytes], int | None]:
    """A function giving the log time of a CDR message of ``msg_class`` [ns], None if unstamped.

    Parameters
    ----------
    msg_class : type
        The rclpy message class (its field table tells where the stamp is).
    """
    first = _first_type(msg_class)
    if first in _STAMP_TYPES:
        return stamped_first
    if first.startswith("sequence<") and "/" in first:
        element = first[len("sequence<"):-1]
        package, name = element.split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), name)
        if _first_type(cls) in _STAMP_TYPES:
            return stamped_sequence_first
    return lambda data: None


class LogClock:
    """The recorder's log-time clock: header stamps, carried on by the wall clock.

    Messages are logged at their stamps; a message without one at the newest stamp so far.
    :meth:`now` is the newest stamp plus the wall time since it arrived, so that "how old is
    the open chunk" (crash safety: a chunk reaches the disk within its duration) still means
    wall time when no message arrives.
    """

    def __init__(self) -> None:
        self._stamp_ns = 0
        self._wall_ns: int | None = None

    def log_time(self, stamp_ns: int | None, wall_ns: int) -> int:
        """Log time of a message with header stamp ``stamp_ns`` (None: unstamped)."""
        if stamp_ns is None:
            return self._stamp_ns
        if stamp_ns >= self._stamp_ns or self._wall_ns is None:
            self._stamp_ns, self._wall_ns = stamp_ns, wall_ns
        return stamp_ns

    def now(self, wall_ns: int | None = None) -> int:
        """The current log time [ns]."""
        wall = time.time_ns() if wall_ns is None else wall_ns
        return self._stamp_ns + (wall - self._wall_ns if self._wall_ns is not None else 0)
