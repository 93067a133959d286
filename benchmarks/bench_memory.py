"""Peak memory of a closed-loop run: 30 s (``crater-mars``) and 10 minutes (``flat-stiff``).

Each figure comes from a fresh process (peak RSS, ``ru_maxrss``, is per process): imports and
a 0.5 s warm-up run (numba cache loaded) first, then the run. Printed: the RSS after warm-up,
the peak during the run and the growth per simulated second, for the default recording
(every tick of truth and sensors) and for ``truth_every=10, record_sensors=False`` (what a
long run or a sweep keeps). Best (lowest) of ``REPEATS`` with min/median/max.

Run: ``.venv/bin/python benchmarks/bench_memory.py``
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys

REPEATS = 5
CASES = (("crater-mars", 30.0), ("flat-stiff", 600.0))
RECORDINGS = (("every tick, with sensors", 1, True), ("truth_every=10, no sensors", 10, False))

CHILD = r"""
import dataclasses, json, resource, sys
from monopod_bringup.runner import run
from monopod_sim import scenario
name, duration, every, sensors = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), sys.argv[4] == "1"
sc = scenario.load(name)
sc = sc.replace(duration_s=duration,
                terrain=dataclasses.replace(sc.terrain, length_m=max(40.0, duration * 0.7)))
run(sc.replace(duration_s=0.5))
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
result = run(sc, truth_every=every, record_sensors=sensors)
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"base_kB": base, "peak_kB": peak, "status": result.status,
                  "sim_s": float(result.truth[-1, 0])}))
"""


def measure(name: str, duration: float, every: int, sensors: bool) -> dict:
    """One fresh process: RSS after warm-up and peak RSS of the run [kB]."""
    out = subprocess.run([sys.executable, "-c", CHILD, name, str(duration), str(every),
                          "1" if sensors else "0"], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    print(f"== peak RSS of a closed-loop run, fresh process each, best of {REPEATS} "
          f"(load {os.getloadavg()[0]:.1f}) ==")
    for name, duration in CASES:
        for label, every, sensors in RECORDINGS:
            runs = [measure(name, duration, every, sensors) for _ in range(REPEATS)]
            growth = sorted((r["peak_kB"] - r["base_kB"]) / 1024 for r in runs)
            peaks = sorted(r["peak_kB"] / 1024 for r in runs)
            r = runs[0]
            print(f"  {name} {duration:5.0f} s, {label:27s}: peak {peaks[0]:6.1f} MB "
                  f"(min/median/max {peaks[0]:.1f}/{statistics.median(peaks):.1f}/"
                  f"{peaks[-1]:.1f}), growth over warm-up {growth[0]:6.1f} MB = "
                  f"{growth[0] * 1024 / r['sim_s']:6.1f} kB per simulated s ({r['status']})")


if __name__ == "__main__":
    main()
