"""Is every sensor tick in the bag? Gaps in the 1 kHz stamp sequence, at record time and after.

Sensor ticks are stamped on a fixed grid (``t_k = t_0 + k / rate``; the simulator's t_0 is 0, a
hardware driver's its clock at the release, e.g. epoch time), so a lost message shows as a
stamp step larger than one period on its topic: the recorder counts and reports gaps as they
happen (:class:`StampSequence`), and ``monopod launch`` checks the closed bag against the
simulator's last tick (:func:`sensor_gaps`), which also catches a loss at the end.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from monopod_msgs_py.cdr import stamp_ns
from monopod_bag.reader import BagReader
from monopod_msgs_py import topics


@dataclass
class StampSequence:
    """The stamps of one sensor topic as they arrive, with the ticks missing between them.

    Attributes
    ----------
    period_ns : int
        Tick period [ns].
    last_ns : int or None
        Latest stamp seen.
    missing : int
        Ticks missing so far (stamp steps beyond one period).
    count : int
        Stamps seen.
    """

    period_ns: int
    last_ns: int | None = None
    missing: int = 0
    count: int = 0

    def add(self, ns: int) -> int:
        """Record stamp ``ns``; the number of ticks missing just before it (0 if none)."""
        gap = 0
        if self.last_ns is not None:
            # Half a period of slack: stamps are rounded to the nanosecond.
            gap = max(0, int(round((ns - self.last_ns) / self.period_ns)) - 1)
            self.missing += gap
        self.last_ns = ns if self.last_ns is None else max(self.last_ns, ns)
        self.count += 1
        return gap


def sensor_gaps(bag: str | Path, period_ns: int, first_ns: int | None = 0,
                last_ns: int | None = None) -> dict[str, int]:
    """Ticks missing per sensor topic of a closed bag (topics with none are left out).

    Parameters
    ----------
    bag : path
        Bag directory or ``.mcap`` file.
    period_ns : int
        Tick period [ns].
    first_ns, last_ns : int or None
        The ticks that were published, first and last stamps [ns], on the stamps' own clock
        (the simulator's from 0, a driver's epoch clock). ``first_ns`` None: from the
        earliest stamp recorded on any sensor topic; ``last_ns`` None: up to the latest.
        Ticks are counted from the first one, so an epoch origin costs nothing.
    """
    with BagReader(bag) as reader:
        names = [t.name for t in topics.SENSOR_TOPICS]
        stamps: dict[str, list[int]] = {n: [] for n in names if n in reader.topics}
        for msg in reader.raw_messages(list(stamps)):
            stamps[msg.topic].append(stamp_ns(msg.data))
    arrays = {n: np.array(v, dtype=np.int64) for n, v in stamps.items()}
    seen = [a for a in arrays.values() if a.size]
    if first_ns is None:
        first_ns = min((int(a.min()) for a in seen), default=0)
    end = last_ns if last_ns is not None else max((int(a.max()) for a in seen),
                                                  default=first_ns)
    expected = max(0, (end - first_ns + period_ns // 2) // period_ns + 1)
    out = {n: expected for n in names if n not in arrays}
    for name, ns in arrays.items():
        # Integer arithmetic: epoch stamps (~1.8e18 ns) do not fit a float to the ns. Each
        # stamp counts for its nearest tick (jittered stamps included).
        ticks = np.unique((ns - first_ns + period_ns // 2) // period_ns)
        lost = expected - int(np.count_nonzero((ticks >= 0) & (ticks < expected)))
        if lost:
            out[name] = lost
    return out
