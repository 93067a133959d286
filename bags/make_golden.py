"""Regenerate the golden bags: the paper's scenarios recorded from the real node graph in lockstep.

For each scenario this runs ``monopod launch PRESET --mode lockstep --duration S`` (simulator,
controller and recorder as separate processes over loopback DDS) into a scratch directory,
then stores

* ``bags/<preset>/`` -- the bag (rosbag2 directory: ``metadata.yaml`` + ``<preset>_0.mcap``,
  zstd chunks), every contract topic: sensors, commands, estimate, truth, reliable ``/clock``,
  and what a viewer needs (``/robot_description``, ``/tf``, both marker topics), logged at
  their header stamps (sim time);
* ``bags/<preset>.yaml`` -- the scenario file the simulator ran (the preset with the duration
  set), which ``monopod bag plot`` and the replay tests read.

A golden bag is accepted only if it holds every sensor tick and every ``/clock`` tick, one
``/tf`` per state estimate, the robot description, and its stride commands equal the headless
runner's for the same scenario (lockstep must be exact). Usage::

    .venv/bin/python bags/make_golden.py [PRESET ...] [--domain-id N]
"""
from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from monopod_msgs_py import topics  # noqa: E402
from monopod_sim import scenario as scenario_mod  # noqa: E402
from monopod_bringup import launch, runner  # noqa: E402
from monopod_bag import BagError, BagReader, recover  # noqa: E402
from monopod_bringup.replay import (compare_commands, recorded_commands,  # noqa: E402
                                   sensor_ticks)

BAGS_DIR = Path(__file__).resolve().parent
# Durations: Fig 4 settles within ~8 strides and then tracks; the crater runs cross the
# crater (x = 2..6 m) at 0.45-0.6 m/s and end a little past its far rim.
GOLDEN_S: dict[str, float] = {"fig4-mars-rough": 10.0, "crater-earth": 11.0,
                              "crater-mars": 11.0, "crater-moon": 11.0}
RECORDED = [t.name for t in topics.ALL_TOPICS]


def record(sc: scenario_mod.Scenario, domain_id: int, out: Path) -> tuple[Path | None, str]:
    """One lockstep recording of ``sc`` into ``out``: (bag, "") if it is complete and exact,
    else (None, why)."""
    graph, codes = launch.launch(sc, out, "lockstep", record=True, domain_id=domain_id,
                                 record_topics=RECORDED)
    if set(codes.values()) != {0}:
        return None, f"graph failed, exit codes {codes}"
    expected = round(sc.duration_s * sc.sensors.rate_hz) + 1
    try:
        with BagReader(graph.files.bag) as reader:
            n_ticks = len(sensor_ticks(reader))
            mismatch = compare_commands(runner.run(sc).commands, recorded_commands(reader))
            counts = {name: info.message_count for name, info in reader.topics.items()}
    except BagError as exc:          # a tick the recorder lost in the middle of the run
        return None, str(exc)
    if n_ticks != expected:
        return None, f"bag holds {n_ticks} of {expected} sensor ticks"
    if mismatch:
        return None, f"lockstep bag differs from the headless run: {mismatch}"
    viewer = {topics.CLOCK.name: expected, topics.ROBOT_DESCRIPTION.name: 1,
              topics.TF.name: counts.get(topics.STATE_ESTIMATE.name, -1)}
    short = {name: (counts.get(name, 0), n) for name, n in viewer.items()
             if counts.get(name, 0) != n}
    if short or not counts.get(topics.MARKERS.name) or not counts.get(topics.ROBOT_MARKERS.name):
        return None, f"viewer topics incomplete (recorded, expected): {short or 'markers'}"
    return graph.files.bag, ""


def make(preset: str, domain_id: int, scratch: Path, attempts: int = 3) -> Path:
    """Record one golden bag (retrying a recording that lost messages); its directory."""
    sc = scenario_mod.load(preset).replace(duration_s=GOLDEN_S[preset])
    for attempt in range(1, attempts + 1):
        bag, why = record(sc, domain_id, scratch / f"{preset}-{attempt}")
        if bag is not None:
            break
        print(f"{preset}: attempt {attempt} rejected: {why}", file=sys.stderr, flush=True)
    else:
        raise SystemExit(f"{preset}: no acceptable recording in {attempts} attempts")
    dest = BAGS_DIR / preset
    if dest.exists():
        shutil.rmtree(dest)
    # recover() of a complete bag is a faithful copy that also names the MCAP file after dest.
    recover(bag, dest)
    shutil.copyfile(bag.parent / "scenario.yaml", BAGS_DIR / f"{preset}.yaml")
    return dest


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("presets", nargs="*", metavar="PRESET",
                        help=f"default: all of {', '.join(GOLDEN_S)}")
    parser.add_argument("--domain-id", type=int, default=62, help="ROS_DOMAIN_ID of the graphs")
    args = parser.parse_args()
    # (argparse rejects a list default together with choices, hence the explicit check)
    unknown = sorted(set(args.presets) - set(GOLDEN_S))
    if unknown:
        parser.error(f"not a golden scenario: {', '.join(unknown)}")
    args.presets = args.presets or list(GOLDEN_S)
    with tempfile.TemporaryDirectory(prefix="monopod-golden-") as tmp:
        for preset in args.presets:
            dest = make(preset, args.domain_id, Path(tmp))
            size = sum(f.stat().st_size for f in dest.iterdir())
            with BagReader(dest) as reader:
                strides = reader.topics[topics.STRIDE_COMMAND.name].message_count
            print(f"{dest}: {size / 1e6:.2f} MB, {strides} stride commands", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
