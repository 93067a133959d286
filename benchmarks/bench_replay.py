"""Replay and recording throughput, in sensor messages per second (a tick = 3 messages).

* Replay through the controller core: a golden bag's sensor ticks decoded from CDR
  (:func:`monopod_bringup.replay.sensor_ticks`) and fed to a controller built from its scenario
  (:func:`monopod_bringup.replay.replay`), end to end and each stage alone; also the core fed
  one tick at a time, as the controller node does. Target: >= 20k msg/s end to end.
* Recording to disk: ``benchmarks/bench_bag.py``'s figures (target >= 50k msg/s).
"""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_bag import recording_rates  # noqa: E402

from monopod_sim import scenario as scenario_mod  # noqa: E402
from monopod_bag import BagReader  # noqa: E402
from monopod_bringup.replay import replay, scenario_path, sensor_ticks  # noqa: E402
from monopod_bringup.setups import controller_setup  # noqa: E402

BAG = Path(__file__).resolve().parents[1] / "bags" / "fig4-mars-rough"
REPEATS = 3   # best of: the machine is shared, the minimum is the least disturbed run


def _best(fn) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(REPEATS):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return best, out


def replay_rates() -> dict[str, float]:
    """Sensor messages per second: ``decode``, ``core``, ``end_to_end``, ``core_per_tick``."""
    setup = controller_setup(scenario_mod.load(scenario_path(BAG)))
    setup.build().initial_command()          # compile / load the kernels outside the timing
    with BagReader(BAG) as reader:
        t_decode, ticks = _best(lambda: sensor_ticks(reader))
        t_core, _ = _best(lambda: replay(setup, ticks))
        t_all, _ = _best(lambda: replay(setup, sensor_ticks(reader)))

    def per_tick() -> None:
        controller = setup.build()
        controller.initial_command()
        for row in ticks:
            controller.process(row[None, :])
    t_tick, _ = _best(per_tick)
    n = 3 * len(ticks)
    return {"decode": n / t_decode, "core": n / t_core, "end_to_end": n / t_all,
            "core_per_tick": n / t_tick, "messages": n}


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    r = replay_rates()
    print(f"replay {BAG.name} ({r['messages']:,.0f} sensor msgs), best of {REPEATS}:")
    print(f"  decode CDR -> tick rows:        {r['decode']:,.0f} msg/s")
    print(f"  controller core, batched:       {r['core']:,.0f} msg/s")
    print(f"  end to end (decode + core):     {r['end_to_end']:,.0f} msg/s")
    print(f"  controller core, tick by tick:  {r['core_per_tick']:,.0f} msg/s (as the node)")
    print(f"  target >= 20,000 msg/s end to end: "
          f"{'met' if r['end_to_end'] >= 20_000 else 'MISSED'}")
    w = recording_rates()
    print("record sensor ticks to disk (bench_bag):")
    print(f"  pre-serialized bytes:           {w['raw']:,.0f} msg/s "
          f"({w['bytes_per_msg']:.0f} B/msg on disk)")
    print(f"  recorder path (stamp + write):  {w['recorder']:,.0f} msg/s")
    print(f"  serialize + write:              {w['serialize']:,.0f} msg/s")
    print(f"  target >= 50,000 msg/s recorder path: "
          f"{'met' if w['recorder'] >= 50_000 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
