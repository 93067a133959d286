"""``monopod launch``: run simulator, controller and recorder as a ROS 2 graph
(:mod:`monopod_bringup.launch`), then report exit codes and what the bag holds."""
from __future__ import annotations

import argparse
import sys
import time

from monopod_bag import BagReader
from monopod_bringup.launch import DOMAIN_RANGE, HARDWARE, Graph, launch
from monopod_msgs_py import topics as contract
from monopod_sim import scenario as scenario_mod
from monopod_tools.errors import UsageError
from monopod_tools.outdir import check_free, check_writable

MIN_BAG_BYTES_PER_S = 80_000
"""A lower bound of a recorded graph's bag growth (the golden 1 kHz bags take 330 kB per
simulated second): less free space than this times the duration is refused up front."""


def _report(graph: Graph, codes: dict[str, int], record: bool) -> None:
    print("exit codes: " + ", ".join(f"{k} {v}" for k, v in codes.items()))
    if record and (graph.files.bag / "metadata.yaml").is_file():
        with BagReader(graph.files.bag) as bag:  # a killed recorder leaves no metadata.yaml
            counts = ", ".join(f"{name} {info.message_count}"
                               for name, info in sorted(bag.topics.items()))
            print(f"bag {graph.files.bag}: {bag.message_count} messages ({counts})")


def _run(args: argparse.Namespace) -> int:
    sc = scenario_mod.load(args.scenario)
    if args.duration is not None:
        sc = sc.replace(duration_s=args.duration)     # range-checked as in a file
    check_writable(args.out)
    if not args.no_record:
        check_free(args.out, int(MIN_BAG_BYTES_PER_S * sc.duration_s * sc.sensors.rate_hz / 1000))
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise UsageError(f"--domain-id must be in 0..232, got {args.domain_id}")
    record = not args.no_record
    missing = [t.name for t in contract.SENSOR_TOPICS
               if args.record_topics and t.name not in args.record_topics]
    if missing:
        # The simulator counts the recorder among the sensor subscribers it waits for.
        raise UsageError(f"--record-topics must include the sensor topics; missing "
                         f"{', '.join(missing)}")
    start = time.monotonic()
    graph, codes = launch(sc, args.out, args.mode, record, args.domain_id, args.record_topics,
                          hardware=args.hardware,
                          foxglove_port=args.foxglove_port if args.foxglove else None)
    print(f"graph ran {time.monotonic() - start:.1f} s wall")
    _report(graph, codes, record)
    # The one line that says how the run ended; its exit code (README, "Exit codes").
    print(f"monopod launch: {graph.outcome.message}",
          file=sys.stdout if graph.outcome.code == 0 else sys.stderr)
    return graph.outcome.code


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``launch``."""
    p = sub.add_parser("launch", help="run simulator, controller and recorder as a ROS 2 graph")
    p.add_argument("scenario", help="scenario YAML file or preset name")
    p.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep",
                   help="lockstep: wait for each command (deterministic); realtime: wall clock")
    p.add_argument("--hardware", choices=HARDWARE, default="sim",
                   help="the robot: sim (the simulator node) or mock (the template hardware "
                        "driver on its mock two-mass hopper, real time, epoch stamps)")
    p.add_argument("--duration", type=float, help="override duration_s [s]")
    p.add_argument("--out", default="out/launch", help="params files, bag and logs go here")
    p.add_argument("--no-record", action="store_true", help="do not start the recorder")
    p.add_argument("--record-topics", nargs="+", default=[], metavar="TOPIC",
                   help="record only these topics (default: every contract topic); the "
                        "sensor topics must be among them, the simulator waits for their "
                        "recorder subscription")
    p.add_argument("--foxglove", action="store_true",
                   help="serve every topic over the Foxglove WebSocket protocol (127.0.0.1)")
    p.add_argument("--foxglove-port", type=int, default=8765, help="port (default %(default)s)")
    p.add_argument("--domain-id", type=int,
                   help=f"ROS_DOMAIN_ID (default: random in {DOMAIN_RANGE[0]}..{DOMAIN_RANGE[1]})")
    p.set_defaults(func=_run)
