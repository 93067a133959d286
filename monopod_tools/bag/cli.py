"""``monopod bag info|recover|plot``, ``monopod record`` and ``monopod play``."""
from __future__ import annotations

import argparse

from monopod_tools.bag.info import bag_info_main
from monopod_tools.bag.reader import recover
from monopod_tools.bag.writer import BagError
from monopod_tools.cli import UsageError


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
    from monopod_tools.bag.plot import plot_main
    return plot_main(args)


def _passthrough(main):
    return lambda args: main(args.rest)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bag``, ``record`` and ``play``."""
    bag = sub.add_parser("bag", help="inspect, repair or plot rosbag2 (MCAP) bags")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="ACTION")
    bag_sub.required = True
    p = bag_sub.add_parser("info", help="topics, types, counts, duration (like ros2 bag info)",
                           add_help=False)
    p.add_argument("rest", nargs=argparse.REMAINDER)
    p.set_defaults(func=_passthrough(bag_info_main))
    p = bag_sub.add_parser("recover", help="salvage the readable prefix of a damaged bag")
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
    from monopod_tools.play_node import play_main
    from monopod_tools.record_node import record_main
    for name, main, text in (("record", record_main, "record contract topics into a bag"),
                             ("play", play_main, "publish a bag's topics with their timing")):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("rest", nargs=argparse.REMAINDER)
        p.set_defaults(func=_passthrough(main))
