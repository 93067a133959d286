"""Real-time scheduling for a node process: SCHED_FIFO and locked memory, where permitted.

A process of the real-time class preempts every normal process on its core, so other work on
a loaded machine no longer delays a 1 kHz tick by a time slice (several ms). It is set for
every thread of the process (the DDS threads too), where permitted (root or CAP_SYS_NICE);
the kernel's RT throttling (95 % of each second by default) keeps a runaway loop from locking
a core. ``mlockall`` keeps page faults out of the tick (best effort). Used by the simulator
(realtime mode) and the controller node, and by a hardware driver node.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

DEFAULT_PRIORITY = 50
"""SCHED_FIFO priority of a realtime driver or simulator (1..99; normal processes are 0)."""
_MCL_CURRENT, _MCL_FUTURE = 1, 2


def set_realtime_priority(priority: int) -> str:
    """Put this process in SCHED_FIFO at ``priority`` (0: leave it alone); what happened.

    Returns
    -------
    str
        One phrase for the log: ``SCHED_FIFO priority 50, memory locked``, or why not.
    """
    if priority <= 0:
        return "normal scheduling (realtime_priority 0)"
    try:
        # Every thread of the process: pid 0 is only the calling thread on Linux.
        for tid in map(int, os.listdir("/proc/self/task")):
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, AttributeError, OSError) as exc:
        return f"normal scheduling (SCHED_FIFO not permitted: {exc})"
    locked = "memory locked"
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
            locked = f"memory not locked (errno {ctypes.get_errno()})"
    except OSError:
        locked = "memory not locked"
    return f"SCHED_FIFO priority {priority}, {locked}"
