"""``monopod bag info|recover|plot``, ``monopod record`` and ``monopod play``.

The record and play commands turn their options into the nodes' parameters
(:mod:`monopod_bag.record_node`, :mod:`monopod_bag.play_node`, imported when run: they load
rclpy); the nodes' own console scripts take ROS arguments only.
"""
from __future__ import annotations

import argparse
import math
import sys

from monopod_bag.info import __doc__ as info_doc
from monopod_bag.info import bag_info
from monopod_bag.reader import recover
from monopod_bag.writer import DEFAULT_CHUNK_DURATION_S, DEFAULT_CHUNK_SIZE, BagError
from monopod_tools.errors import OneLineParser, UsageError

RECORD_DESCRIPTION = "Record contract topics into a rosbag2 bag (Ctrl-C or SIGTERM ends it)."
PLAY_DESCRIPTION = "Play a rosbag2 bag: republish its messages with their recorded timing."


def info_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``monopod bag info``."""
    parser.add_argument("bag", help="bag directory or .mcap file")


def info_run(args: argparse.Namespace) -> int:
    """Print the info of ``args.bag``; exit 0, or 2 with a one-line error."""
    try:
        print(bag_info(args.bag))
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def bag_info_main(argv: list[str] | None = None) -> int:
    """Command line: ``bag_info BAG``; exit 0, or 2 with a one-line error."""
    parser = OneLineParser(prog="monopod bag info", description=info_doc)
    info_arguments(parser)
    return info_run(parser.parse_args(argv))


def record_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``monopod record`` (shared by the ``monopod`` CLI and
    :func:`record_main`)."""
    parser.add_argument("topics", nargs="*", help="topics (default: all contract topics)")
    parser.add_argument("-o", "--output", default="", help="bag directory to create")
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE,
                        help="MCAP chunk size in bytes (default %(default)s)")
    parser.add_argument("--chunk-duration", type=float, default=DEFAULT_CHUNK_DURATION_S,
                        metavar="S", help="close a chunk after this much log time [s] "
                                          "(default %(default)s): what a SIGKILL can lose")


def record_run(args: argparse.Namespace) -> int:
    """Record with parsed :func:`record_arguments` options; exit 0, or 2 on bad input."""
    if args.chunk_size < 1:
        print("error: --chunk-size must be >= 1", file=sys.stderr)
        return 2
    if not 0 < args.chunk_duration <= 3600:
        print("error: --chunk-duration must be in (0, 3600] s", file=sys.stderr)
        return 2
    from rclpy.parameter import Parameter

    from monopod_bag import record_node
    overrides = [Parameter("output", value=args.output),
                 Parameter("chunk_size", value=args.chunk_size),
                 Parameter("chunk_duration_s", value=float(args.chunk_duration))]
    if args.topics:
        overrides.append(Parameter("topics", value=list(args.topics)))
    return record_node.run(None, overrides)


def record_main(argv: list[str] | None = None) -> int:
    """Command line ``monopod record [-o BAG] [TOPIC ...]``; exit 0, or 2 on bad input."""
    parser = OneLineParser(prog="monopod record", description=RECORD_DESCRIPTION)
    record_arguments(parser)
    return record_run(parser.parse_args(argv))


def play_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``monopod play`` (shared by the ``monopod`` CLI and :func:`play_main`)."""
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    parser.add_argument("--clock", action="store_true", help="publish /clock from the bag")
    parser.add_argument("--loop", action="store_true", help="repeat forever")
    parser.add_argument("--topics", nargs="+", default=[], help="topics to play")
    parser.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                        help="wait for N matched subscriptions per topic before starting")
    parser.add_argument("--wait-for-topics", nargs="+", default=[],
                        help="topics to wait on (default: all played)")
    parser.add_argument("--lockstep", action="store_true",
                        help="play the sensor topics to a live controller, waiting for its "
                             "command at each recorded decision tick")
    parser.add_argument("--skip-gaps", action="store_true",
                        help="play pauses in log time over a day as none (default: refuse "
                             "such a bag, e.g. one whose stamps jump by years)")


def play_run(args: argparse.Namespace) -> int:
    """Play with parsed :func:`play_arguments` options; exit 0, or 2 on bad input."""
    if not (args.rate > 0 and math.isfinite(args.rate)):
        print(f"error: --rate must be a finite number > 0, got {args.rate}", file=sys.stderr)
        return 2
    if args.wait_for_subscribers < 0:
        print("error: --wait-for-subscribers must be >= 0", file=sys.stderr)
        return 2
    from rclpy.parameter import Parameter

    from monopod_bag import play_node
    overrides = [Parameter("bag", value=args.bag), Parameter("rate", value=args.rate),
                 Parameter("clock", value=args.clock), Parameter("loop", value=args.loop),
                 Parameter("wait_for_subscribers", value=args.wait_for_subscribers),
                 Parameter("lockstep", value=args.lockstep),
                 Parameter("skip_gaps", value=args.skip_gaps)]
    if args.topics:
        overrides.append(Parameter("topics", value=args.topics))
    if args.wait_for_topics:
        overrides.append(Parameter("wait_for_topics", value=args.wait_for_topics))
    return play_node.run(None, overrides)


def play_main(argv: list[str] | None = None) -> int:
    """Command line ``monopod play BAG [--rate R] [--clock] [--loop] ...``; exit 2 on bad input."""
    parser = OneLineParser(prog="monopod play", description=PLAY_DESCRIPTION)
    play_arguments(parser)
    return play_run(parser.parse_args(argv))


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
    for name, arguments, run, text, description in (
            ("record", record_arguments, record_run, "record contract topics into a bag",
             RECORD_DESCRIPTION),
            ("play", play_arguments, play_run, "publish a bag's topics with their timing",
             PLAY_DESCRIPTION)):
        p = sub.add_parser(name, help=text, description=description)
        arguments(p)
        p.set_defaults(func=run)
