"""Pacing the simulator's realtime mode: absolute deadlines, a real-time scheduling class.

Five things keep a 1 kHz tick on time in Python (docs/architecture.md, "Realtime mode"):

* **Absolute deadlines.** Tick k is due at ``start + k * period``, never "a period after the
  last one", so a late tick does not shift every later one.
* **SCHED_FIFO and locked memory** (:mod:`monopod_msgs_py.rt_sched`): other work on a loaded
  machine no longer delays a tick by a time slice.
* **No full garbage collections** during the run (:func:`no_full_collections`).
* **The executor between ticks** (:func:`wait_in`, also now and then when behind), **the
  commands before every tick** (:func:`take_messages`).
* **Never flat out.** A loop that fell behind still sleeps :data:`BEHIND_SLEEP_S` a tick
  while it catches up, as the hardware driver's does: without it the simulator used a whole
  core and starved the recorder, which lost half the ticks (measured 2026-12-17).

The helpers live in :mod:`monopod_msgs_py.rt_sched`, shared with the hardware driver (which
paces its ticks the same way); this module names them for the simulator.
"""
from __future__ import annotations

from monopod_msgs_py.rt_sched import (BEHIND_SLEEP_S, DEFAULT_PRIORITY, GC_EVERY_TICKS,
                                      TIMER_SPIN_TICKS, no_full_collections,
                                      set_realtime_priority, take_messages, wait_in,
                                      wait_until)

__all__ = ["BEHIND_SLEEP_S", "DEFAULT_PRIORITY", "GC_EVERY_TICKS", "TIMER_SPIN_TICKS",
           "no_full_collections", "set_realtime_priority", "take_messages", "wait_in",
           "wait_until"]
