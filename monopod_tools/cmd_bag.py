"""``monopod bag info|recover|plot``, ``monopod record`` and ``monopod play``."""
from __future__ import annotations

import argparse

from monopod_bag.info import __doc__ as info_doc
from monopod_bag.info import add_arguments as info_arguments
from monopod_bag.info import run_args as info_run
from monopod_bag.reader import recover
from monopod_bag.writer import BagError
from monopod_tools.errors import UsageError


def _recover(args: argparse.Namespace) -> int:
    try:
        res = recover(args.bag, args.out)
    except BagError as exc:
        raise UsageError(str(exc)) from None
    print(res.report())
    return 0


def _plot(args: argparse.Namespace) -> int:
    # Imported on use: plotting loads matplotlib, the plant and the controller, which the
    # other bag commands do not need.
    from monopod_tools.bag_plot import plot_main
    return plot_main(args)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bag``, ``record`` and ``play``."""
    bag = sub.add_parser("bag", help="inspect, repair or plot rosbag2 (MCAP) bags",
                         description="Inspect, repair or plot rosbag2 (MCAP) bags.")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="ACTION")
    bag_sub.required = True
    p = bag_sub.add_parser("info", help="topics, types, counts, duration (like ros2 bag info); "
                                        "verifies every CRC",
                           description=info_doc)
    info_arguments(p)
    p.set_defaults(func=info_run)
    p = bag_sub.add_parser("recover", help="salvage every intact chunk of a damaged or "
                                           "unfinished bag",
                           description="Copy every intact chunk of a damaged or unfinished "
                                       "(killed) bag into a new, closed bag and say exactly "
                                       "what was lost.")
    p.add_argument("bag")
    p.add_argument("--out", help="new bag directory (default BAG_recovered)")
    p.set_defaults(func=_recover)
    p = bag_sub.add_parser("plot", help="forward velocity, body height, leg angle and commanded "
                                        "torque of a recorded run (the paper's Fig 4/6/7 panels)")
    p.add_argument("bag")
    p.add_argument("--out", help="PNG to write (default BAG.png next to the bag)")
    p.add_argument("--scenario", help="scenario file for the ground under the body (default: "
                                      "BAG.yaml or scenario.yaml next to the bag)")
    p.set_defaults(func=_plot)
    from monopod_bag import play_node, record_node
    for name, module, text in (("record", record_node, "record contract topics into a bag"),
                               ("play", play_node, "publish a bag's topics with their timing")):
        p = sub.add_parser(name, help=text, description=module.DESCRIPTION)
        module.add_arguments(p)
        p.set_defaults(func=module.run_args)
