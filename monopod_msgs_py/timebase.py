"""The contract's time base: how sensor stamps are read, by the controller and by a driver.

Contract v2 (docs/contract.md, "Time base"):

* A stamp is the driver's **measurement** of when the tick was sampled, on any clock (epoch
  wall time, a monotonic clock, simulation time from 0). Only differences of stamps are used.
* The **run starts** at the first tick the controller receives after the start-up handshake:
  its stamp is the origin, run time ``t = (stamp - origin) / 1e9`` [s]. Target-change times
  (``target_changes.t_s``) are run times.
* Stamps jitter (a driver stamping at publish time: +-0.5 ms is fine), ticks may be missing
  (a dropped sample) and a message may come late or out of order. The controller integrates
  over the stamp differences it gets (dt from stamps, never ``1 / rate``), drops a tick whose
  stamp is not newer than the last one it used (late), and counts the missing ones.
* The time base is **broken** when a stamp goes back by more than ``max_backstep_s`` or jumps
  forward by more than ``max_gap_s``: the estimate can no longer be trusted, so the controller
  sends the safe command (:data:`monopod_msgs_py.driver.SAFE_STRIDE`) and stops commanding.

Pure Python on integer nanoseconds (no ROS, no numpy): a float second count cannot hold an
epoch stamp to the nanosecond.
"""
from __future__ import annotations

import enum
from dataclasses import dataclass

from monopod_msgs_py.ranges import bounded, check

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class TimeBaseLimits:
    """Bounds beyond which a stream of stamps is a broken time base.

    Attributes
    ----------
    max_gap_s : float
        Largest forward step between two accepted ticks [s]. 20 ms is 20 ticks at 1 kHz:
        the estimator integrates the IMU blind over a gap, and a touchdown inside a long gap
        would be dated wrongly.
    max_backstep_s : float
        A tick older than the newest accepted one by at most this much is a late or
        out-of-order tick (dropped and counted); by more, the clock went backwards [s].
    """

    max_gap_s: float = bounded(0.02, 0.0, 3600.0, lo_open=True, unit="s")
    max_backstep_s: float = bounded(0.005, 0.0, 3600.0, unit="s")

    def __post_init__(self) -> None:
        check(self)


class Verdict(enum.Enum):
    """What to do with a tick, by its stamp."""

    ACCEPT = "accept"   # newer than the last accepted tick, within the gap bound: use it
    LATE = "late"       # not newer than the last accepted one (late or out of order): drop
    BROKEN = "broken"   # the time base is broken (see TimeBaseLimits)


class TickClock:
    """Reads a stream of tick stamps: run time, late and missing ticks, time-base errors.

    Parameters
    ----------
    rate_hz : float
        Nominal tick rate (only for counting missing ticks and the measured rate).
    limits : TimeBaseLimits
        When the time base counts as broken.

    Attributes
    ----------
    origin_ns, last_ns : int or None
        Stamp of the run's first tick and of the newest accepted tick.
    accepted, late : int
        Ticks used, and ticks dropped as late or out of order.
    error : str or None
        Why the time base broke (None while it is sound); once set it stays set.
    max_step_ns : int
        Largest step between two accepted ticks.
    """

    def __init__(self, rate_hz: float, limits: TimeBaseLimits = TimeBaseLimits()) -> None:
        if not rate_hz > 0.0:
            raise ValueError(f"rate_hz must be > 0, got {rate_hz!r}")
        self.rate_hz = rate_hz
        self.limits = limits
        self._max_gap_ns = round(limits.max_gap_s * NS_PER_S)
        self._max_back_ns = round(limits.max_backstep_s * NS_PER_S)
        self.origin_ns: int | None = None
        self.last_ns: int | None = None
        self.accepted = 0
        self.late = 0
        self.max_step_ns = 0
        self.error: str | None = None

    def check(self, ns: int) -> Verdict:
        """Classify the tick stamped ``ns`` and update the counters (call once per tick)."""
        if self.error is not None:
            return Verdict.BROKEN
        if self.last_ns is None:
            self.origin_ns = self.last_ns = ns
            self.accepted = 1
            return Verdict.ACCEPT
        step = ns - self.last_ns
        if step <= 0:
            if -step > self._max_back_ns:
                self.error = (f"stamps went backwards by {-step / 1e6:.3f} ms (bound "
                              f"{self.limits.max_backstep_s * 1e3:g} ms) at run time "
                              f"{self.seconds(self.last_ns):.3f} s")
                return Verdict.BROKEN
            self.late += 1
            return Verdict.LATE
        if step > self._max_gap_ns:
            self.error = (f"gap of {step / 1e6:.3f} ms between ticks (bound "
                          f"{self.limits.max_gap_s * 1e3:g} ms) at run time "
                          f"{self.seconds(self.last_ns):.3f} s")
            return Verdict.BROKEN
        self.max_step_ns = max(self.max_step_ns, step)
        self.last_ns = ns
        self.accepted += 1
        return Verdict.ACCEPT

    def seconds(self, ns: int) -> float:
        """Run time [s] of stamp ``ns`` (exact for run times below ~52 days)."""
        if self.origin_ns is None:
            raise ValueError("no tick yet: the run has not started")
        return (ns - self.origin_ns) / NS_PER_S

    @property
    def span_s(self) -> float:
        """Run time of the newest accepted tick [s] (0 before the first)."""
        return 0.0 if self.last_ns is None else self.seconds(self.last_ns)

    @property
    def missing(self) -> int:
        """Ticks the nominal rate expects over the span that were not accepted (missing
        or dropped as late). Jitter does not accumulate: it is counted over the whole span."""
        if self.last_ns is None:
            return 0
        return max(0, round(self.span_s * self.rate_hz) + 1 - self.accepted)
