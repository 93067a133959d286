"""The one ``main()`` skeleton of every monopod node (simulator, controller, recorder, player,
and any hardware driver node).

rclpy's lifecycle has pitfalls that each node would otherwise handle again
(docs/architecture.md): ``EventsExecutor.spin()`` hangs on SIGINT, so nodes loop on
``spin_once``; the executor must be shut down explicitly before the node is destroyed (else
EventsExecutor with shared-memory transport segfaults at exit); and ``rclpy.shutdown()`` must
not run twice. Bad parameters and bad ROS arguments (a missing ``--params-file``) end the node
while it is built with one line on stderr and exit code 2 (:mod:`monopod_msgs_py.node_params`);
a failure once it runs is logged with its traceback, exit code :data:`EXIT_NODE_FAILED`.

This module imports rclpy: only node modules use it, never the pure cores.
"""
from __future__ import annotations

import os
import sys
import time
import traceback
from pathlib import Path
from typing import Callable, TypeVar

import signal

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from monopod_msgs_py import stop_signals
from monopod_msgs_py.node_params import ParamError, check_ros_argv, init_ros
from monopod_msgs_py.rt_sched import wait_in

EXECUTORS: dict[str, type[Executor]] = {"events": EventsExecutor,
                                        "single_threaded": SingleThreadedExecutor}
"""Executors a node's ``executor`` parameter may name."""
EXIT_OK, EXIT_BAD_PARAMETERS = 0, 2
EXIT_NODE_FAILED = 70
"""A node that failed while running (an exception: a bug, a lost device), not on bad input:
sysexits' EX_SOFTWARE, distinct from every node's own codes (0 done, 1 robot failed, 2 bad
input, 3 peer lost)."""
EXECUTOR_FROM_PARAMETER = "parameter"
"""``executor=`` value of :func:`run_node`: the node's own ``executor`` parameter decides."""

HEARTBEAT_ENV = "MONOPOD_HEARTBEAT_DIR"
"""Environment variable naming a directory: each node touches ``<dir>/<node name>`` every
:data:`HEARTBEAT_PERIOD_S` of wall time from its executor, so a supervisor (``monopod
launch``) sees a node that is alive but no longer spinning (hung, stopped)."""
HEARTBEAT_PERIOD_S = 0.5
POLL_PERIOD_S = 1e-3
"""How often :func:`spin` takes a node's polled subscriptions (:mod:`monopod_msgs_py.polled`):
one sensor period at 1 kHz, so a tick waits at most this long in the queue [s]."""
LATE_HANDLERS = 10
"""Executor handlers a poll runs when the node is behind (its polls then batches of up to
:data:`~monopod_msgs_py.polled.TAKE_LIMIT` messages a topic): a recorder behind its 1 kHz
topics with one handler a poll let its other topics' events pile up ahead of its heartbeat,
and the supervisor ended the run (measured 2026-12-17)."""

N = TypeVar("N", bound=Node)


def running() -> bool:
    """False once a stop signal arrived (or the context was shut down): what every node's
    loop tests instead of ``rclpy.ok()``, which stays True under our signal handling."""
    return rclpy.ok() and not stop_signals.requested()


def _stopping() -> bool:
    return not running()


def spin_until(executor: Executor, ready: Callable[[], bool], timeout_s: float,
               when_stopping: bool = False) -> bool:
    """Spin ``executor`` until ``ready()``; False on timeout after ``timeout_s`` [s, wall
    clock] or, unless ``when_stopping`` (a node finishing its work after a stop signal), on a
    stop signal."""
    deadline = time.monotonic() + timeout_s
    while not ready():
        if time.monotonic() > deadline or not (running() or when_stopping):
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def attach_heartbeat(node: Node) -> None:
    """Touch ``$MONOPOD_HEARTBEAT_DIR/<node name>`` periodically (nothing if unset).

    A steady-clock timer: it fires only while the node's executor spins, which is the point.
    Tick loops and polled nodes also beat from their loop (:class:`LoopBeat`): one that is
    behind its 1 kHz work gets few executor handlers, which is slow, not hung (measured: a
    recorder and a simulator behind on a loaded machine were declared hung and the run
    ended, with the robot in its bands).
    """
    directory = os.environ.get(HEARTBEAT_ENV)
    if not directory:
        return
    path = Path(directory) / node.get_name()
    path.touch()
    node.heartbeat_path = path
    node.create_timer(HEARTBEAT_PERIOD_S, lambda: _beat(path),
                      clock=Clock(clock_type=ClockType.STEADY_TIME))


def _beat(path: Path) -> None:
    """One heartbeat. The heartbeat is the supervisor's, never a reason for the node to fail:
    a file removed under it is made again (measured: a launch's output directory deleted
    mid-run killed every node with a traceback), any other error leaves the file stale, which
    the supervisor reports as the hang it then is."""
    try:
        os.utime(path)
    except FileNotFoundError:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.touch()
        except OSError:
            pass
    except OSError:
        pass


class LoopBeat:
    """The heartbeat (:func:`attach_heartbeat`) from a node's own loop: call it with the
    monotonic time [ns] each turn; it beats every :data:`HEARTBEAT_PERIOD_S` (nothing if the
    node has no heartbeat). For loops that are behind and so spin their executor little: a
    loop that turns is slow, not hung."""

    def __init__(self, node: Node) -> None:
        self._path = getattr(node, "heartbeat_path", None)
        self._period_ns = round(HEARTBEAT_PERIOD_S * 1e9)
        self._next_ns = 0

    def __call__(self, now_ns: int) -> None:
        if self._path is not None and now_ns >= self._next_ns:
            _beat(self._path)
            self._next_ns = now_ns + self._period_ns


def spin(node: Node, executor: Executor) -> int:
    """Spin until shutdown (Ctrl-C, SIGTERM); exit code 0.

    A node with polled subscriptions (a non-empty ``polled``, :mod:`monopod_msgs_py.polled`)
    has them taken every ``node.poll_period_s`` (default :data:`POLL_PERIOD_S`) of wall time
    (absolute deadlines; a node that
    fell behind takes again at once, without a burst of catch-up polls) and waits for the
    next one in its executor, so timers and the low-rate topics run in between
    (:func:`~monopod_msgs_py.rt_sched.wait_in`: :data:`LATE_HANDLERS` handlers a poll when
    the node is behind).
    The loop beats the heartbeat too (:func:`attach_heartbeat`). What arrived after the last
    poll is taken once more at a stop.
    """
    polled = getattr(node, "polled", None)
    if not polled:
        while running():
            executor.spin_once(timeout_sec=0.1)
        return EXIT_OK
    period_ns = round(getattr(node, "poll_period_s", POLL_PERIOD_S) * 1e9)
    beat = LoopBeat(node)
    due = time.monotonic_ns()
    while running():
        polled.take_all()
        now = time.monotonic_ns()
        beat(now)
        due = max(due + period_ns, now)
        wait_in(executor, due, LATE_HANDLERS)
    if rclpy.ok():
        polled.take_all()           # what arrived since the last poll (a recorder writes it)
    return EXIT_OK


def attach_diagnostics(node: Node) -> None:
    """Publish ``node.diagnostics()`` (a list of :class:`~monopod_msgs_py.diagnostics.Status`)
    on ``/diagnostics`` every :data:`~monopod_msgs_py.diagnostics.DIAGNOSTICS_PERIOD_S` of
    wall time, from the node's executor (nothing if the node has no ``diagnostics``).

    The timer runs on the steady clock (node health), the stamp on the run's clock: the node's
    ``run_clock`` (:class:`~monopod_msgs_py.diagnostics.RunClock`, given one here if it has
    none), fed with the run's stamps the node sees; nothing is published before the first.
    """
    report = getattr(node, "diagnostics", None)
    if report is None:
        return
    from diagnostic_msgs.msg import DiagnosticArray
    from monopod_msgs_py import diagnostics, topics
    if getattr(node, "run_clock", None) is None:
        node.run_clock = diagnostics.RunClock()
    publisher = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                      topics.DIAGNOSTICS.qos.profile())
    node.create_timer(diagnostics.DIAGNOSTICS_PERIOD_S,
                      lambda: diagnostics.publish(publisher, node.run_clock, report()),
                      clock=Clock(clock_type=ClockType.STEADY_TIME))


def start_ros(args: list[str] | None, label: str) -> int | None:
    """``rclpy.init`` on the node's ROS arguments; None, or the exit code if they are bad
    (one line on stderr) or a stop signal came during it."""
    try:
        # rclpy's handlers would shut the context down under the node's constructor (a
        # traceback) and end logging: ours only note the signal, loops test running().
        init_ros(args, signal_handlers=False)
    except ParamError as exc:
        print(f"{label}: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    if stop_signals.requested():           # during rclpy.init itself
        rclpy.try_shutdown()
        return EXIT_OK
    return None


def help_requested(args: list[str] | None, label: str, doc: str) -> bool:
    """True, after printing ``doc`` as the node's help, when ``args`` are ``PROG -h|--help
    ...``: the caller returns :data:`EXIT_OK` without initialising rclpy or starting anything."""
    if not args or len(args) < 2 or args[1] not in ("-h", "--help"):
        return False
    try:
        check_ros_argv(args[:2], label, doc)     # prints the help, then SystemExit(0)
    except SystemExit:
        pass
    return True


def run_node(make_node: Callable[[], N], *, label: str, args: list[str] | None,
             body: Callable[[N, Executor | None], int] = spin,
             executor: str | None = EXECUTOR_FROM_PARAMETER,
             bad_input: tuple[type[Exception], ...] = (ValueError,),
             close: Callable[[N], None] | None = None,
             prepare: Callable[[N], None] | None = None) -> int:
    """Initialise rclpy, build the node, run it, and always clean up; the exit code.

    Bad input is what goes wrong while the node is *built* (``make_node``, the executor
    parameter): one line on stderr, exit code 2. What goes wrong once it runs (``prepare``,
    ``body``, ``close``) is a node failure: the traceback goes to the node's log (stderr and
    the ROS log file), exit code :data:`EXIT_NODE_FAILED`. Every node gets the heartbeat
    (:func:`attach_heartbeat`) and, if it has a ``diagnostics()`` method, ``/diagnostics``
    at 1 Hz (:func:`attach_diagnostics`).

    Parameters
    ----------
    make_node : callable
        Builds the node (after ``rclpy.init``); raises one of ``bad_input`` on bad parameters.
    label : str
        Prefix of the one-line error message (``"monopod_sim"`` prints ``monopod_sim: ...``).
    args : list of str or None
        Command line for ``rclpy.init`` (None: no ROS arguments).
    body : callable
        ``(node, executor) -> exit code``; default :func:`spin`.
    executor : str or None
        A key of :data:`EXECUTORS`, :data:`EXECUTOR_FROM_PARAMETER` (read the node's
        ``executor`` parameter), or None: ``body`` gets no executor (it makes its own).
    bad_input : tuple of exception types
        Errors that mean bad input while the node is built: reported on one line, exit 2.
    close : callable, optional
        ``node -> None``, run before the node is destroyed (close a bag, log totals).
    prepare : callable, optional
        ``node -> None``, run after the node is built and before it joins its executor
        (which takes the entities a node has then): late subscriptions.
    """
    if help_requested(args, label, sys.modules[make_node.__module__].__doc__ or ""):
        return EXIT_OK
    previous = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    # From here a stop is recorded and the node cleans up (before: it ends the process at once).
    stop_signals.install(deferred=True)
    try:
        return _run_node(make_node, label, args, body, executor, bad_input, close, prepare)
    finally:
        stop_signals.reset()
        for sig, handler in previous.items():
            if handler is not None:
                signal.signal(sig, handler)


def _build(make_node, label, executor, bad_input) -> tuple[Node | None, str | None, int | None]:
    """Build the node and pick its executor: (node, executor kind, None) or, on bad input or
    a stop, (node or None, None, exit code)."""
    node = None
    try:
        with stop_signals.interruptible():
            node = make_node()
        kind = executor
        if kind == EXECUTOR_FROM_PARAMETER:
            kind = node.get_parameter("executor").value
        if kind is not None and kind not in EXECUTORS:
            raise ParamError(f"parameter executor: one of {', '.join(EXECUTORS)}, "
                             f"got {kind!r}")
        return node, kind, None
    except (KeyboardInterrupt, ExternalShutdownException, stop_signals.Stop):
        return node, None, EXIT_OK
    except (*bad_input, ParamError, ParameterException) as exc:
        if _stopping():
            return node, None, EXIT_OK
        print(f"{label}: {exc}", file=sys.stderr)
        return node, None, EXIT_BAD_PARAMETERS
    except Exception:
        # A signal shut the context down under the constructor (RCLError "context is
        # invalid"): a clean stop, not a crash.
        if _stopping():
            return node, None, EXIT_OK
        raise


def _run_node(make_node, label, args, body, executor, bad_input, close, prepare) -> int:
    if stop_signals.requested():
        return EXIT_OK                     # stopped while importing: nothing to clean up
    code = start_ros(args, label)
    if code is not None:
        return code
    node: N | None = None
    spinner: Executor | None = None
    try:
        node, kind, code = _build(make_node, label, executor, bad_input)
        if code is not None:
            return code
        if _stopping():
            return EXIT_OK
        attach_diagnostics(node)
        if prepare is not None:
            prepare(node)
            if _stopping():
                return EXIT_OK
        attach_heartbeat(node)
        if kind is not None:
            spinner = EXECUTORS[kind]()
            spinner.add_node(node)
        return body(node, spinner)
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_OK
    except Exception:
        # A signal shut the context down under whatever ran (a publish after shutdown): a
        # clean stop. Anything else is the node failing, not bad input.
        if _stopping():
            return EXIT_OK
        return _failed(node, label)
    finally:
        if spinner is not None:
            spinner.shutdown()
        if node is not None:
            if close is not None:
                close(node)
            polled = getattr(node, "polled", None)
            if polled is not None:
                polled.destroy()
            node.destroy_node()
        rclpy.try_shutdown()


def _failed(node: Node | None, label: str) -> int:
    """Log the exception being handled, with its traceback, in the node's log."""
    text = f"{label}: node failed:\n{traceback.format_exc()}".rstrip()
    if node is not None:
        node.get_logger().error(text)
    else:
        print(text, file=sys.stderr)
    return EXIT_NODE_FAILED
