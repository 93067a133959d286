"""Pacing the simulator's realtime mode: absolute deadlines, a real-time scheduling class.

Three things keep a 1 kHz tick on time in Python (docs/architecture.md, "Realtime mode"):

* **Absolute deadlines.** Tick k is due at ``start + k * period``, never "a period after the
  last one", so a late tick does not shift every later one. The wait sleeps until
  :data:`SPIN_NS` before the deadline, then polls the clock: the last fraction of a
  millisecond is not left to the scheduler's wake-up latency.
* **SCHED_FIFO and locked memory** (:mod:`monopod_msgs_py.rt_sched`): other work on a loaded
  machine no longer delays a tick by a time slice.
* **No full garbage collections** during the run (:func:`no_full_collections`).

The helpers live in :mod:`monopod_msgs_py.rt_sched`, shared with the hardware driver (which
paces its ticks the same way); this module names them for the simulator.
"""
from __future__ import annotations

from monopod_msgs_py.rt_sched import (DEFAULT_PRIORITY, GC_EVERY_TICKS, SPIN_NS,
                                      no_full_collections, set_realtime_priority, wait_until)

__all__ = ["DEFAULT_PRIORITY", "GC_EVERY_TICKS", "SPIN_NS", "no_full_collections",
           "set_realtime_priority", "wait_until"]
