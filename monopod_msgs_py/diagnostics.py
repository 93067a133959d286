"""Node health as plain data, published on ``/diagnostics`` at 1 Hz (contract v2).

Every monopod node that talks to the robot (simulator, hardware driver, controller) publishes
one ``diagnostic_msgs/DiagnosticArray`` per second with one :class:`Status` per concern
(``"monopod_control: time base"``, ...): a level, a one-line message and key/value figures.
:func:`monopod_msgs_py.convert.diagnostics_to_msg` builds the message; this module has no ROS
import so that the pure cores can build statuses.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

DIAGNOSTICS_PERIOD_S = 1.0
"""Publishing period of ``/diagnostics`` [s, wall clock]."""


class Level(enum.IntEnum):
    """``diagnostic_msgs/DiagnosticStatus`` levels."""

    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3


@dataclass(frozen=True)
class Status:
    """One line of a node's health.

    Attributes
    ----------
    name : str
        ``"<node>: <concern>"``.
    level : Level
        Worst condition of the concern.
    message : str
        One line for a human.
    values : dict
        Figures by name; floats are formatted with 6 significant digits.
    hardware_id : str
        The robot (``"monopod"``).
    """

    name: str
    level: Level
    message: str
    values: dict[str, object] = field(default_factory=dict)
    hardware_id: str = "monopod"

    def key_values(self) -> list[tuple[str, str]]:
        """``values`` as (key, text) pairs."""
        def text(v: object) -> str:
            if isinstance(v, float):
                return "nan" if math.isnan(v) else f"{v:.6g}"
            return str(v)
        return [(k, text(v)) for k, v in self.values.items()]


class RateMeter:
    """Events per second of wall time between two reads (sensor rate, command rate)."""

    def __init__(self, now_s: float) -> None:
        self._count = 0
        self._since = now_s

    def add(self, n: int = 1) -> None:
        """Count ``n`` events."""
        self._count += n

    def read(self, now_s: float) -> float:
        """Rate since the previous read [1/s]; restarts the count."""
        span = now_s - self._since
        rate = self._count / span if span > 0 else 0.0
        self._count, self._since = 0, now_s
        return rate
