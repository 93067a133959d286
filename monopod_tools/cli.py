"""The ``monopod`` command line.

Each subcommand lives in the module that implements it and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (``args -> exit code``). Bad input
(:class:`~monopod_tools.errors.UsageError`, a scenario's ``ScenarioError``, an argparse error)
is reported on one line with exit code 2, never a traceback; an unreachable ``--scheduler``
with exit code 69 (:data:`~monopod_tools.errors.EXIT_UNREACHABLE`). No library module imports this one.
"""
from __future__ import annotations

import argparse
import sys

from monopod_sim.scenario import ScenarioError
from monopod_tools import (animate, cmd_bag, cmd_config, cmd_launch, cmd_scenarios,
                           cmd_simulate, contract_check, experiments, sweep)
from monopod_tools.errors import (EXIT_BAD_INPUT, EXIT_UNREACHABLE, UnreachableError,
                                  UsageError)

# Modules providing subcommands, in the order `monopod --help` lists them.
COMMAND_MODULES = (cmd_scenarios, cmd_simulate, cmd_bag, sweep, experiments, animate, cmd_launch,
                   cmd_config, contract_check)


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (argparse prints its whole usage first):
    ``monopod play: error: argument --rate: invalid float value: 'abc' (see monopod play
    --help)``, exit code 2. Subparsers inherit the class."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {' '.join(message.split())} "
                                  f"(see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = OneLineParser(
        prog="monopod", description="Monopod x-MP hopping on viscoplastic planetary terrain.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for module in COMMAND_MODULES:
        module.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``monopod`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, UsageError) as exc:
        print(f"monopod {args.command}: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except UnreachableError as exc:
        print(f"monopod {args.command}: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE
    except KeyboardInterrupt:
        print(f"monopod {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
