"""Throughput of the Figs 8-9 gravity sweep: simulated seconds per wall second (target >= 1500).

Runs the experiment's sweep (crater, 35 gravities, 18 s each) on a Dask LocalCluster on
loopback with one single-threaded worker per core. The cluster is started and every worker's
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
            spec = sweep.load_spec(experiments.gravity_spec(tmp_path / "gravity-sweep"))
            t1 = time.perf_counter()
            table = sweep.run_sweep(spec, scheduler=cluster.scheduler_address, progress=False)
            wall = time.perf_counter() - t1
            client.close()
    sim = float(table["sim_s"].sum())
    per_run = table["sim_s"] / table["wall_s"]
    print(f"workers: {workers}, runs: {len(table)} ({(table['status'] != 'completed').sum()} "
          f"not completed), cluster start + warm-up: {startup:.1f} s")
    print(f"simulated {sim:.0f} s in {wall:.1f} s wall: {sim / wall:.0f} sim-s per wall-s "
          f"(target >= {TARGET:.0f}); per-run realtime factor median {per_run.median():.0f}")


if __name__ == "__main__":
    main()
