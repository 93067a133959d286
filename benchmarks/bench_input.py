"""Large and hostile input files: how long a valid 50 MB file takes to load, and how fast the
hostile ones are refused (issue 22). Prints wall min / median / max of 3 runs (1 for the
slow ones) and the CPU time.

    python benchmarks/bench_input.py
"""
from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from monopod_msgs_py import yaml12
from monopod_sim import scenario
from monopod_sim.params import SOIL_PRESETS
from monopod_sim.terrain import from_csv


def _time(fn, repeat: int = 3) -> str:
    """Wall min / median / max and the median CPU time of ``fn`` (a refusal counts as done);
    on a shared machine the CPU time is the figure that does not depend on the others' load."""
    wall, cpu = [], []
    for _ in range(repeat):
        start, start_cpu = time.perf_counter(), time.process_time()
        try:
            fn()
        except (yaml12.InputError, ValueError):
            pass
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return (f"wall {min(wall):.3f} / {statistics.median(wall):.3f} / {max(wall):.3f} s, "
            f"CPU {statistics.median(cpu):.3f} s")


def main() -> None:
    print(f"load average {os.getloadavg()[0]:.1f}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        big_yaml = tmp / "big.yaml"
        line = "    " + "x" * 95 + "\n"
        with big_yaml.open("w") as f:
            f.write("name: big\nduration_s: 1.0\ndescription: |\n")
            f.write(line * (50 * 10 ** 6 // len(line)))
        print(f"scenario with a {big_yaml.stat().st_size / 1e6:.0f} MB description, loaded: "
              + _time(lambda: scenario.load(big_yaml)))
        commands = tmp / "commands.yaml"
        with commands.open("w") as f:
            f.write("duration_s: 3600.0\ncommands:\n")
            f.write("".join(f"  - {{t_s: {i * 0.01:.2f}, speed_mps: 0.5}}\n"
                            for i in range(100_000)))
        print(f"scenario with 100,000 commands ({commands.stat().st_size / 1e6:.1f} MB), "
              "loaded: " + _time(lambda: scenario.load(commands), 1))
        csv = tmp / "t.csv"
        x = np.linspace(-2.0, 9998.0, 2_400_000)
        np.savetxt(csv, np.column_stack([x, 0.01 * np.sin(x)]), delimiter=",", header="x,y",
                   comments="", fmt="%.6f")
        print(f"CSV terrain of {csv.stat().st_size / 1e6:.0f} MB (2.4e6 rows, 10 km), loaded: "
              + _time(lambda: from_csv(csv, SOIL_PRESETS["stiff"]), 1))
        huge = tmp / "huge.yaml"
        with huge.open("wb") as f:
            f.truncate(10 ** 9)
        print("1 GB file refused: " + _time(lambda: yaml12.load_file(huge)))
        items = ["&a0 [lol]"] + [f"&a{i} [{', '.join([f'*a{i - 1}'] * 9)}]" for i in range(1, 9)]
        bomb = f"gravity: [{', '.join(items)}]\n"
        print("billion laughs refused: " + _time(lambda: yaml12.load(bomb)))
        deep = "gravity: " + "[" * 100_000 + "]" * 100_000
        print("100,000-deep list refused: " + _time(lambda: yaml12.load(deep)))


if __name__ == "__main__":
    main()
