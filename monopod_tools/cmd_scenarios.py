"""``monopod scenarios [show NAME]``: list the shipped scenarios or print one."""
from __future__ import annotations

import argparse

from monopod_sim import scenario


def _run(args: argparse.Namespace) -> int:
    if args.action == "show":
        if not args.name:
            raise scenario.ScenarioError("show needs a scenario NAME")
        print(scenario.preset_text(args.name), end="")
        return 0
    for name in scenario.preset_names():
        print(f"{name:20s} {scenario.load(name).description}")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add the ``scenarios`` subcommand."""
    p = sub.add_parser("scenarios", help="list the shipped scenarios, or show one's YAML")
    p.add_argument("action", nargs="?", choices=["list", "show"], default="list")
    p.add_argument("name", nargs="?")
    p.set_defaults(func=_run)
