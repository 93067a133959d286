"""SIGINT / SIGTERM handled from a node process's first instruction, so a stop at any moment
of start-up ends the node cleanly.

Without this, a signal during start-up either kills the process mid-import (SIGTERM's default
action), raises ``KeyboardInterrupt`` inside an import (a traceback, or an import that
swallows it and a node that then ran a whole scenario), or -- once ``rclpy.init`` has
installed its handlers -- invalidates the ROS context under the node's constructor
(``RCLError: ... context is invalid``, a traceback).

Three pieces close every window:

* :func:`blocked` -- the launcher starts each node with SIGINT and SIGTERM *blocked* (the
  signal mask survives ``exec``), so a signal sent while the interpreter itself starts up stays
  pending instead of acting;
* :data:`BOOTSTRAP` -- the launcher runs ``python -c BOOTSTRAP <module> ...`` rather than
  ``python -m <module>``: its first statement is :func:`install`, which installs the handler
  and unblocks, before the node's package (numpy, mcap, numba: seconds on a loaded machine) is
  imported;
* the handler -- until the node's main has taken over (:func:`install` with ``deferred``,
  called by :func:`monopod_msgs_py.node_main.run_node` just before ``rclpy.init``) nothing is
  open, so a stop ends the process at once with exit code 0; from then on it records the
  signal and :func:`monopod_msgs_py.node_main.run_node` ends the node with exit code 0 after
  its normal clean-up (a bag is closed). While the node is built (:func:`interruptible`:
  loading compiled kernels takes seconds on a loaded machine) the handler also raises
  :class:`Stop`, so the constructor is abandoned instead of finished.

Once the node's main has returned, :func:`run_module` ends the process with ``os._exit``:
everything is closed by then, and the interpreter's own finalization (module teardown, the
DDS participant's threads) took another 0.55 s on a quiet machine -- a quarter of the 2 s a
stopped node has.

A node started by hand with ``python -m`` installs the handler from its module's first line
(``if __name__ == "__main__": stop_signals.install()``); only the interpreter's own start-up
before that line then follows Python's defaults. No rclpy import here: this runs before rclpy
is loaded.
"""
from __future__ import annotations

import contextlib
import os
import signal
import sys
from types import FrameType
from typing import Iterator

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)
BOOTSTRAP = "from monopod_msgs_py.stop_signals import run_module; run_module()"
"""``python -c`` code that runs ``sys.argv[1]`` as ``__main__`` (like ``-m``) with the stop
handler installed first (:func:`run_module`)."""

_received: list[int] = []
_deferred = False
_interruptible = False


class Stop(BaseException):
    """A stop signal during an :func:`interruptible` phase (not an ``Exception``: nothing in
    the interrupted code should catch it)."""


def _note(signum: int, frame: FrameType | None) -> None:
    global _interruptible
    if not _deferred:
        # Start-up: nothing is open yet (no ROS context, no file), nothing to clean up.
        os._exit(0)
    _received.append(signum)
    if _interruptible:
        _interruptible = False          # once: the caller's clean-up runs undisturbed
        raise Stop


def _unraisable(hook_args) -> None:
    """``sys.unraisablehook`` while :func:`interruptible`: a :class:`Stop` that the handler
    raised inside a finaliser (a ``__del__`` run by the collector) cannot unwind the phase and
    would print "Exception ignored ... Traceback"; it is dropped, the signal stays noted, and
    the caller stops once the phase is done."""
    if not isinstance(hook_args.exc_value, Stop):
        sys.__unraisablehook__(hook_args)


@contextlib.contextmanager
def interruptible() -> Iterator[None]:
    """A phase that a stop signal abandons by raising :class:`Stop` in it (one already
    received raises at once); the caller catches it and cleans up (and checks
    :func:`requested` after the phase: a Stop raised inside a finaliser is dropped)."""
    global _interruptible
    if _received:
        raise Stop
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _unraisable
    _interruptible = True
    try:
        yield
    finally:
        _interruptible = False
        sys.unraisablehook = previous_hook


def install(deferred: bool | None = None) -> None:
    """Handle SIGINT and SIGTERM (idempotent) and unblock them (a pending one is handled now).

    ``deferred=True``: the caller cleans up itself, from now on a signal is only recorded
    (:func:`requested`); ``None`` keeps the current mode (initially: end at once).
    """
    global _deferred
    if deferred is not None:
        _deferred = deferred
    for sig in STOP_SIGNALS:
        signal.signal(sig, _note)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)


@contextlib.contextmanager
def blocked() -> Iterator[None]:
    """SIGINT and SIGTERM blocked in the calling thread: processes started inside inherit the
    mask, so they cannot be stopped before they have installed their handler
    (:func:`install`). A signal to the caller meanwhile is delivered on leaving."""
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


LAUNCHER_ENV = "MONOPOD_LAUNCHER_PID"
"""Set by ``monopod launch`` for the nodes it starts: its process id (:func:`follow_launcher`)."""
_PR_SET_PDEATHSIG = 1      # <linux/prctl.h>
_launcher: int | None = None


def orphaned() -> bool:
    """Whether the launcher this process follows (:func:`follow_launcher`) is gone: its peers
    are stopping at the same moment, so waiting for one of them (the simulator for the
    recorder's last ticks) only delays the stop."""
    if _launcher is None:
        return False
    if os.getppid() != _launcher:
        return True
    # Killed, the launcher's threads exit one by one: the signal comes when the thread that
    # started us has gone, while the dying process may still be our parent.
    try:
        with open(f"/proc/{_launcher}/stat", "rb") as f:
            state = f.read().rsplit(b")", 1)[1].split()[0]
    except (OSError, IndexError):
        return True
    return state in (b"Z", b"X")


def follow_launcher() -> None:
    """Stop (SIGTERM, handled like any stop) when the process named by :data:`LAUNCHER_ENV`
    dies, however it dies (SIGKILL, the OOM killer): the nodes run in sessions of their own, so
    nothing else would end them, and orphaned nodes ran on (a controller warning forever, a
    recorder holding its bag open). Linux's parent-death signal; if the launcher is already
    gone, the signal is sent at once."""
    global _launcher
    launcher = os.environ.pop(LAUNCHER_ENV, "")
    if not launcher.isdigit():
        return
    _launcher = int(launcher)
    import ctypes
    ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    if orphaned():
        os.kill(os.getpid(), signal.SIGTERM)


def run_module() -> None:
    """``python -c BOOTSTRAP MODULE ARGS...``: install the handler (and
    :func:`follow_launcher`), then run ``MODULE`` as ``python -m MODULE ARGS...`` would; its
    ``sys.exit`` ends the process at once (:func:`exit_now`). An uncaught exception takes
    Python's usual way out (a traceback)."""
    install()
    follow_launcher()
    import runpy
    del sys.argv[0]                         # "-c"; run_module puts the module's path there
    try:
        runpy.run_module(sys.argv[0], run_name="__main__", alter_sys=True)
    except SystemExit as done:
        exit_now(done.code)
    exit_now(0)


def exit_now(code: int | str | None) -> None:
    """End the process with ``code`` (as ``sys.exit`` would read it) after flushing standard
    output and error, without the interpreter's finalization: for a node whose clean-up is
    done."""
    if code is not None and not isinstance(code, int):
        print(code, file=sys.stderr)
        code = 1
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code or 0)


def record(signum: int) -> None:
    """Note that stop signal ``signum`` has arrived (a handler of the caller's own: the
    ``monopod`` command line's, a launched graph's), so that :func:`requested` says so to
    every later stage of the process."""
    _received.append(signum)


def requested() -> bool:
    """Whether a stop signal has arrived."""
    return bool(_received)


def name() -> str:
    """Name of the first stop signal received ("" if none)."""
    return signal.Signals(_received[0]).name if _received else ""


def reset() -> None:
    """Forget the signals received (a process that runs several nodes in turn)."""
    _received.clear()
