"""SIGINT / SIGTERM noted from the first line of a node process, so a stop at any moment of
start-up ends the node cleanly.

Without this, a signal during start-up either kills the process mid-import (SIGTERM's default
action), raises ``KeyboardInterrupt`` inside an import that swallows it (the node then ran a
whole scenario), or -- once ``rclpy.init`` has installed its handlers -- invalidates the ROS
context under the node's constructor (``RCLError: ... context is invalid``, a traceback).

Node modules import this module before anything heavy and call :func:`install`; the handler
only records the signal. rclpy's own handlers, installed later by ``rclpy.init``, chain to it,
so a signal after that both shuts the context down (spin loops end) and is recorded here;
:func:`monopod_msgs_py.node_main.run_node` then ends the node with exit code 0 whatever was
running. No rclpy import here: this runs before rclpy is loaded.
"""
from __future__ import annotations

import signal
from types import FrameType

_received: list[int] = []


def _note(signum: int, frame: FrameType | None) -> None:
    _received.append(signum)


def install() -> None:
    """Record SIGINT and SIGTERM instead of their default actions (idempotent)."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _note)


def requested() -> bool:
    """Whether a stop signal has arrived."""
    return bool(_received)


def name() -> str:
    """Name of the first stop signal received ("" if none)."""
    return signal.Signals(_received[0]).name if _received else ""


def reset() -> None:
    """Forget the signals received (a process that runs several nodes in turn)."""
    _received.clear()
