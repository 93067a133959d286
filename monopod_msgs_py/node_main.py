"""The one ``main()`` skeleton of every monopod node (simulator, controller, recorder, player,
and any hardware driver node).

rclpy's lifecycle has pitfalls that each node would otherwise handle again
(docs/architecture.md): ``EventsExecutor.spin()`` hangs on SIGINT, so nodes loop on
``spin_once``; the executor must be shut down explicitly before the node is destroyed (else
EventsExecutor with shared-memory transport segfaults at exit); and ``rclpy.shutdown()`` must
not run twice. Bad parameters and bad ROS arguments (a missing ``--params-file``) end the node
with one line on stderr and exit code 2 (:mod:`monopod_msgs_py.node_params`).

This module imports rclpy: only node modules use it, never the pure cores.
"""
from __future__ import annotations

import sys
from typing import Callable, TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node

from monopod_msgs_py.node_params import ParamError, init_ros

EXECUTORS: dict[str, type[Executor]] = {"events": EventsExecutor,
                                        "single_threaded": SingleThreadedExecutor}
"""Executors a node's ``executor`` parameter may name."""
EXIT_OK, EXIT_BAD_PARAMETERS = 0, 2
EXECUTOR_FROM_PARAMETER = "parameter"
"""``executor=`` value of :func:`run_node`: the node's own ``executor`` parameter decides."""

N = TypeVar("N", bound=Node)


def spin(node: Node, executor: Executor) -> int:
    """Spin until shutdown (Ctrl-C, SIGTERM); exit code 0."""
    while rclpy.ok():
        executor.spin_once(timeout_sec=0.1)
    return EXIT_OK


def run_node(make_node: Callable[[], N], *, label: str, args: list[str] | None,
             body: Callable[[N, Executor | None], int] = spin,
             executor: str | None = EXECUTOR_FROM_PARAMETER,
             bad_input: tuple[type[Exception], ...] = (ValueError,),
             close: Callable[[N], None] | None = None) -> int:
    """Initialise rclpy, build the node, run it, and always clean up; the exit code.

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
        Errors that mean bad input, anywhere in the run: reported on one line, exit 2.
    close : callable, optional
        ``node -> None``, run before the node is destroyed (close a bag, log totals).
    """
    try:
        init_ros(args)
    except ParamError as exc:
        print(f"{label}: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    node: N | None = None
    spinner: Executor | None = None
    try:
        node = make_node()
        kind = executor
        if kind == EXECUTOR_FROM_PARAMETER:
            kind = node.get_parameter("executor").value
        if kind is not None:
            if kind not in EXECUTORS:
                raise bad_input[0](f"parameter executor: one of {', '.join(EXECUTORS)}, "
                                   f"got {kind!r}")
            spinner = EXECUTORS[kind]()
            spinner.add_node(node)
        return body(node, spinner)
    except (KeyboardInterrupt, ExternalShutdownException):
        return EXIT_OK
    except (*bad_input, ParamError, ParameterException) as exc:
        print(f"{label}: {exc}", file=sys.stderr)
        return EXIT_BAD_PARAMETERS
    finally:
        if spinner is not None:
            spinner.shutdown()
        if node is not None:
            if close is not None:
                close(node)
            node.destroy_node()
        rclpy.try_shutdown()
