"""Pacing the simulator's realtime mode: absolute deadlines, a real-time scheduling class.

Three things keep a 1 kHz tick on time in Python (docs/architecture.md, "Realtime mode"):

* **Absolute deadlines.** Tick k is due at ``start + k * period``, never "a period after the
  last one", so a late tick does not shift every later one. The wait sleeps in the executor
  (commands still arrive) until :data:`SPIN_NS` before the deadline, then polls the clock:
  the last fraction of a millisecond is not left to the scheduler's wake-up latency.
* **SCHED_FIFO and locked memory** (:mod:`monopod_msgs_py.rt_sched`): other work on a loaded
  machine no longer delays a tick by a time slice.
"""
from __future__ import annotations

import contextlib
import gc
import time
from typing import Callable, Iterator

from monopod_msgs_py.rt_sched import DEFAULT_PRIORITY, set_realtime_priority

__all__ = ["DEFAULT_PRIORITY", "SPIN_NS", "no_full_collections", "set_realtime_priority",
           "wait_until"]

SPIN_NS = 150_000
"""The last part of a wait spent polling the clock instead of sleeping [ns]."""


def wait_until(due_ns: int, spin: Callable[[float], None], spin_ns: int = SPIN_NS) -> None:
    """Return at monotonic time ``due_ns``: ``spin(timeout_s)`` (the executor, so messages
    are handled) until ``spin_ns`` before it, then poll the clock."""
    clock = time.monotonic_ns
    while (wait := due_ns - clock()) > spin_ns:
        spin((wait - spin_ns) / 1e9)
    while clock() < due_ns:
        pass


@contextlib.contextmanager
def no_full_collections() -> Iterator[None]:
    """No collection of the old generations while the ticks run (one took tens of ms).

    What exists before the loop is frozen (never scanned again); the per-tick messages die
    by reference counting, so only the young generation is collected, by the caller, in
    steps of well under a millisecond (:func:`gc.collect` ``(0)``).
    """
    gc.collect()
    gc.freeze()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()
        gc.unfreeze()
