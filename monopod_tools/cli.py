"""The ``monopod`` command line.

Each subcommand lives in the module that implements it and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (``args -> exit code``). Bad input
(:class:`~monopod_tools.errors.UsageError`, a scenario's ``ScenarioError``, an argparse error)
is reported on one line with exit code 2, never a traceback; an unreachable ``--scheduler``
with exit code 69 (:data:`~monopod_tools.errors.EXIT_UNREACHABLE`). No library module imports
this one.

Ctrl-C or SIGTERM at any moment ends a command with one line and exit code 130: :func:`main`
handles both before the commands' modules (numpy, scipy, numba: a second or more) are
imported, so only the interpreter's own start-up, before this module runs, is unguarded.
The handler raises ``KeyboardInterrupt`` where the main thread is; where that cannot unwind
(a callback from C) the signal is delivered again, and whatever exception it turns into (an
import's ``ImportError``) still ends the command as interrupted.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading

# Light (no numpy): the commands' modules are imported only once the stop handlers are in.
from monopod_msgs_py import stop_signals
from monopod_tools.errors import EXIT_BAD_INPUT, EXIT_UNREACHABLE, OneLineParser

EXIT_INTERRUPTED = 130
REDELIVER_S = 0.02
"""Delay before a stop swallowed inside a callback from C is delivered again
(:func:`_redeliver`)."""


def _command_modules() -> tuple:
    """Modules providing subcommands, in the order `monopod --help` lists them."""
    from monopod_tools import (animate, cmd_bag, cmd_config, cmd_launch, cmd_scenarios,
                               cmd_simulate, contract_check, experiments, sweep)
    return (cmd_scenarios, cmd_simulate, cmd_bag, sweep, experiments, animate, cmd_launch,
            cmd_config, contract_check)


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = OneLineParser(
        prog="monopod", description="Monopod x-MP hopping on viscoplastic planetary terrain.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in _command_modules():
        module.register(sub)
    return parser


def _interrupt(signum: int, frame: object) -> None:
    # Recorded as well as raised: a stage the interrupt cannot unwind still sees it (a graph
    # about to start stops at once, monopod_bringup.launch).
    stop_signals.record(signum)
    raise KeyboardInterrupt


def _redeliver(hook_args) -> None:
    """``sys.unraisablehook`` while a command runs: a ``KeyboardInterrupt`` that
    :func:`_interrupt` raised inside a callback from C cannot unwind the command; Python
    prints it ("Exception ignored on calling ctypes callback function", a traceback) and
    goes on as if never signalled. Measured: numba's compiler, called while ``launch``
    prepares its graph, calls back into Python through ctypes; a SIGTERM there was lost and
    the whole scenario ran. The signal is sent again shortly, once the main thread is back
    in Python code (or a graph's own handler is in place)."""
    if isinstance(hook_args.exc_value, KeyboardInterrupt) and stop_signals.requested():
        timer = threading.Timer(REDELIVER_S, os.kill,
                                (os.getpid(), signal.Signals[stop_signals.name()]))
        timer.daemon = True
        timer.start()
        return
    sys.__unraisablehook__(hook_args)


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``monopod`` console script."""
    main_thread = threading.current_thread() is threading.main_thread()
    # SIGTERM (systemd, a CI timeout) ends a command as Ctrl-C does: one line, exit 130. SIGINT
    # too, explicitly: a process started in the background by a shell script (a CI runner's
    # `make test`) inherits SIGINT *ignored*, and Python keeps it so; a launch signalled
    # before its graph handler was in then ran its whole scenario (CI: killed after 30 s).
    previous = {sig: signal.signal(sig, _interrupt) for sig in (signal.SIGINT, signal.SIGTERM)} \
        if main_thread else None
    previous_hook = sys.unraisablehook
    sys.unraisablehook = _redeliver
    command = ""
    try:
        from monopod_sim.scenario import ScenarioError
        from monopod_tools.errors import UnreachableError, UsageError
        args = build_parser().parse_args(argv)
        command = f" {args.command}"
        try:
            code = int(args.func(args) or 0)
            if stop_signals.requested() and code != EXIT_INTERRUPTED:
                # Stopped, though the interrupt was swallowed on the way (an import that
                # caught the error it caused): the result is not the full command's.
                raise KeyboardInterrupt
            return code
        except (ScenarioError, UsageError) as exc:
            print(f"monopod {args.command}: {exc}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except UnreachableError as exc:
            print(f"monopod {args.command}: {exc}", file=sys.stderr)
            return EXIT_UNREACHABLE
        except OSError as exc:
            from monopod_msgs_py import files
            if not files.is_disk_full(exc):
                raise
            # Outputs are written complete or not at all (files.atomic_write).
            print(f"monopod {args.command}: {files.disk_full_message(exc.filename or '')}; "
                  f"nothing half-written left", file=sys.stderr)
            return files.EXIT_DISK_FULL
    except BaseException as exc:
        # Once a stop signal has come, whatever unwinds is its consequence: the interrupt
        # raised inside an import or a class body surfaces wrapped (measured: ImportError
        # "numba._devicearray failed to import", RuntimeError "Error calling __set_name__").
        if not (stop_signals.requested() or isinstance(exc, KeyboardInterrupt)):
            raise
        if main_thread:
            # Stopping: a further signal (or one tripped twice while an import was cut
            # short) must not raise again on the way out (measured: exit -2, not 130).
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, signal.SIG_IGN)
            previous = None
        print(f"monopod{command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        sys.unraisablehook = previous_hook
        if main_thread and previous is not None:
            for sig, handler in previous.items():
                if handler is not None:          # None: a handler not set from Python
                    signal.signal(sig, handler)


def console() -> None:
    """Console script ``monopod``: :func:`main` on the command line, then exit. After
    ``launch`` the process ends at once (:func:`~monopod_msgs_py.stop_signals.exit_now`): the
    graph is stopped and its files closed by then, and the interpreter's finalization took
    0.7 s of the 2 s in which a stopped launch must be gone."""
    argv = sys.argv[1:]
    code = main(argv)
    if argv[:1] == ["launch"]:
        from monopod_msgs_py.stop_signals import exit_now
        exit_now(code)
    sys.exit(code)


if __name__ == "__main__":
    console()
