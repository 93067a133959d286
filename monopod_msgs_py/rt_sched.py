"""Real-time scheduling for a node process: SCHED_FIFO and locked memory, where permitted.

A process of the real-time class preempts every normal process on its core, so other work on
a loaded machine no longer delays a 1 kHz tick by a time slice (several ms). It is set for
every thread of the process (the DDS threads too), where permitted (root or CAP_SYS_NICE);
the kernel's RT throttling (95 % of each second by default) keeps a runaway loop from locking
a core. ``mlockall`` keeps page faults out of the tick (best effort). Used by the simulator
(realtime mode), the controller node and the template hardware driver; so are the pacing
helpers below (:func:`wait_until` on absolute deadlines, :func:`no_full_collections`).
"""
from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import gc
import os
import time
from typing import Callable, Iterator

DEFAULT_PRIORITY = 50
"""SCHED_FIFO priority of a realtime driver or simulator (1..99; normal processes are 0)."""
_MCL_CURRENT, _MCL_FUTURE = 1, 2
TIMER_SPIN_TICKS = 20
"""A tick loop spins its executor (timers: diagnostics, heartbeat) every so many ticks only:
``spin_once`` costs ~0.3 ms a call on a slow machine; the messages a tick needs are taken
straight from their subscriptions (:func:`take_messages`)."""
GC_EVERY_TICKS = 100
"""A tick loop collects the young generation every so many ticks
(:func:`no_full_collections`)."""
BEHIND_SLEEP_S = 3e-4
"""What a tick loop that fell behind sleeps before each tick while it catches up: a
SCHED_FIFO loop that stops sleeping keeps the rest of the graph off its core [s]."""


def take_messages(subscription, handler: Callable) -> int:
    """Hand every message waiting on ``subscription`` (an rclpy ``Subscription``) to
    ``handler``, without the executor: a few us a message instead of a ``spin_once``. The
    executor, when spun for its timers, may take one too (the same handler). Returns how
    many were taken."""
    n = 0
    with subscription.handle:
        while (taken := subscription.handle.take_message(subscription.msg_type,
                                                         subscription.raw)) is not None:
            handler(taken[0])
            n += 1
    return n


def set_realtime_priority(priority: int) -> str:
    """Put this process in SCHED_FIFO at ``priority`` (0: leave it alone); what happened.

    Every thread of the process gets ``priority`` (the middleware's receive threads too),
    except the calling thread, the node's own loop, which gets one less: threads of equal
    FIFO priority never preempt each other, so a loop that falls behind (and stops
    sleeping) would otherwise keep its own receive threads off the CPU. Measured on a
    loaded machine: a driver whose loop used its whole core took 4 of 85 stride commands.

    Returns
    -------
    str
        One phrase for the log: ``SCHED_FIFO priority 50 (loop 49), memory locked``, or why
        not.
    """
    if priority <= 0:
        return "normal scheduling (realtime_priority 0)"
    try:
        # Every thread of the process: pid 0 is only the calling thread on Linux.
        for tid in map(int, os.listdir("/proc/self/task")):
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        loop = max(1, priority - 1)
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(loop))
    except (PermissionError, AttributeError, OSError) as exc:
        return f"normal scheduling (SCHED_FIFO not permitted: {exc})"
    locked = "memory locked"
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            locked = f"memory not locked (errno {ctypes.get_errno()})"
    except OSError:
        locked = "memory not locked"
    return f"SCHED_FIFO priority {priority} (loop {loop}), {locked}"


def wait_until(due_ns: int, sleep: Callable[[float], None] = time.sleep) -> None:
    """Return at monotonic time ``due_ns`` (sleeping). Tick k due at ``start + k * period``
    (absolute deadlines): a late tick does not shift every later one.

    No busy wait at the end: a SCHED_FIFO thread's sleep overshoots its deadline by 36 us
    (median) / 177 us (p99) on the quiet 2-core machine and 23 / 39 us with a busy loop per
    core (2026-12-17), well inside the 2 ms a tick may be late at its receiver; polling the
    last 150 us of every period, as before, cost 15 % of a core."""
    clock = time.monotonic_ns
    while (wait := due_ns - clock()) > 0:
        sleep(wait / 1e9)


def wait_in(executor, due_ns: int, late_handlers: int = 1) -> None:
    """Wait in ``executor`` (its ``spin_once``, one handler a call) until ``due_ns``. A loop
    already past its deadline runs ``late_handlers`` handlers instead: one that stays behind
    would otherwise never run its timers (heartbeat, diagnostics) or low-rate topics. (A
    1 kHz tick loop passes 1 every :data:`TIMER_SPIN_TICKS` ticks and 0 otherwise:
    ``spin_once(0)`` costs ~70 us, and one a tick kept a late simulator behind, at 0.46x
    real time.)"""
    if due_ns > time.monotonic_ns():
        wait_until(due_ns, lambda timeout: executor.spin_once(timeout_sec=timeout))
        return
    for _ in range(late_handlers):
        executor.spin_once(timeout_sec=0)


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
