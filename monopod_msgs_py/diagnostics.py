"""Node health as plain data, published on ``/diagnostics`` at 1 Hz (contract v2).

Every monopod node publishes one ``diagnostic_msgs/DiagnosticArray`` per second of wall time
with one :class:`Status` per concern (``"monopod_control: time base"``, ...): a level, a
one-line message and key/value figures. The period is wall time (a node's health must be
reported when no run time flows), but the *stamp* is always the run's clock (:class:`RunClock`:
sim time in simulation, the driver's clock on hardware), so a bag or a live view of a run
spans the run and nothing else. :func:`publish` is the one place a diagnostics stamp is set.
This module imports no ROS package at import time so that the pure cores can build statuses.
"""
from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field
from typing import Callable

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


class ThrottledLog:
    """At most one log line per ``period_s`` of wall time and key; the events in between are
    summed into the next line.

    An rclpy log call costs ~1 ms (caller inspection, console and file sinks): a node that
    logged every lost tick of a loaded run fell further behind with each line it wrote.

    Parameters
    ----------
    emit : callable
        ``line -> None``, e.g. a node logger's ``error``.
    period_s : float
        Minimum wall time between two lines of one key [s].
    """

    def __init__(self, emit: Callable[[str], None], period_s: float = 1.0) -> None:
        self._emit = emit
        self._period_s = period_s
        self._pending: dict[str, tuple[int, float]] = {}   # key: (events, last line's time)

    def event(self, key: str, count: int, line: Callable[[int], str]) -> None:
        """``count`` events of ``key``; ``line(total)`` is logged when the period is up (the
        first event at once)."""
        total, since = self._pending.get(key, (0, -math.inf))
        total += count
        now = time.monotonic()
        if now - since < self._period_s:
            self._pending[key] = (total, since)
            return
        self._pending[key] = (0, now)
        self._emit(line(total))


class RunClock:
    """The run's clock as one node sees it: the newest stamp of the run so far [ns].

    Every stamp a node publishes outside its sensor ticks (diagnostics, above all) comes from
    here, never from the wall clock: the run's clock is the simulator's sim time or the
    hardware driver's clock, whatever its origin (an epoch clock included).

    Parameters
    ----------
    origin_ns : int, optional
        The run's first stamp when the node knows it before any tick (the simulator: 0; a
        driver: the stamp of its tick 0). Without it the clock starts at the first
        :meth:`observe`, and :meth:`now_ns` is None until then.
    """

    def __init__(self, origin_ns: int | None = None) -> None:
        self._ns = origin_ns

    def observe(self, stamp_ns: int) -> None:
        """A stamp of the run (a tick, a message received); the clock never goes back."""
        if self._ns is None or stamp_ns > self._ns:
            self._ns = int(stamp_ns)

    def now_ns(self) -> int | None:
        """The run's time now [ns]: the newest stamp observed; None before the first."""
        return self._ns


def publish(publisher, clock: RunClock, statuses: list[Status]) -> bool:
    """Publish ``statuses`` on ``/diagnostics`` stamped on the run's clock; whether it did.

    Before the run's clock has a time (a controller that has seen no tick yet) nothing is
    published: any stamp would be a guess on another clock (stamping 0 on an epoch driver's
    run put the bag's start in 1970). The node's health is then in its log.

    Parameters
    ----------
    publisher : rclpy.publisher.Publisher
        A ``diagnostic_msgs/DiagnosticArray`` publisher on ``/diagnostics``.
    clock : RunClock
        The node's view of the run's clock.
    statuses : list of Status
        The node's health.
    """
    stamp_ns = clock.now_ns()
    if stamp_ns is None:
        return False
    from monopod_msgs_py.convert import diagnostics_to_msg
    publisher.publish(diagnostics_to_msg(stamp_ns, statuses))
    return True
