"""The ``monopod`` command line.

Each subcommand lives in the module that implements it and exposes ``register(subparsers)``,
which adds its parser and sets ``func`` (``args -> exit code``). Bad input is reported on one
line with exit code 2, never a traceback.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from monopod_sim.scenario import ScenarioError

# Modules providing subcommands, in the order `monopod --help` lists them.
COMMAND_MODULES = (
    "monopod_tools.cmd_scenarios",
    "monopod_tools.cmd_simulate",
    "monopod_tools.bag.cli",
    "monopod_tools.sweep",
    "monopod_tools.experiments",
    "monopod_tools.animate",
    "monopod_tools.launch",
    "monopod_tools.contract_check",
)


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit code 2."""


def build_parser() -> argparse.ArgumentParser:
    """The full argument parser."""
    parser = argparse.ArgumentParser(
        prog="monopod", description="Monopod x-MP hopping on viscoplastic planetary terrain.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``monopod`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ScenarioError, UsageError) as exc:
        print(f"monopod {args.command}: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"monopod {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
