"""Sweep throughput: simulated seconds per wall second (target >= 1500 on 2 cores).

Runs the Figs 8-9 gravity sweep (crater, 35 gravities, 18 s each) and the robustness campaign
(``sweeps/robustness.yaml``: 900 runs of 30 s; target: under 30 s wall) on one Dask
LocalCluster on loopback with one single-threaded worker per core; the workers keep their
loaded numba code from run to run and rows stream to the table as runs finish. The cluster is started and every worker's
numba kernels are loaded by a warm-up sweep first, so the figure measures the sweep itself;
start-up is printed separately. The sum of simulated time includes runs that fell early.
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from distributed import Client

from monopod_tools import experiments, sweep

TARGET = 1500.0
ROBUSTNESS = Path(__file__).resolve().parents[1] / "sweeps" / "robustness.yaml"


def main() -> None:
    """Print start-up time, wall time, simulated time and the throughput."""
    workers = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        tmp_path = Path(tmp)
        t0 = time.perf_counter()
        with sweep.local_cluster(workers) as cluster, Client(cluster) as client:
            warm = tmp_path / "warm.yaml"
            warm.write_text("base: crater-earth\nset: {duration_s: 0.5}\n"
                            f"grid: {{gravity: {[1.0 + i for i in range(workers)]}}}\n")
            sweep.run_sweep(sweep.load_spec(warm), tmp_path / "warm.csv",
                            scheduler=cluster.scheduler_address, progress=False)
            startup = time.perf_counter() - t0
            print(f"workers: {workers}, cluster start + warm-up: {startup:.1f} s, load average "
                  f"{os.getloadavg()[0]:.1f}")
            specs = (("Figs 8-9 gravity sweep",
                      experiments.gravity_spec(tmp_path / "gravity-sweep")),
                     ("robustness campaign", ROBUSTNESS))
            for label, spec_path in specs:
                spec = sweep.load_spec(spec_path)
                t1 = time.perf_counter()
                table = sweep.run_sweep(spec, tmp_path / f"{spec_path.stem}.csv",
                                        scheduler=cluster.scheduler_address, progress=False)
                wall = time.perf_counter() - t1
                sim = float(table["sim_s"].sum())
                per_run = table["sim_s"] / table["wall_s"]
                print(f"{label}: {len(table)} runs ({(table['status'] != 'completed').sum()} not "
                      f"completed), simulated {sim:.0f} s in {wall:.1f} s wall: "
                      f"{sim / wall:.0f} sim-s per wall-s (target >= {TARGET:.0f}); per-run "
                      f"realtime factor median {per_run.median():.0f}")
            client.close()


if __name__ == "__main__":
    main()
