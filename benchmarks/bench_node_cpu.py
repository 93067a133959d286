"""CPU budget per node at 1 kHz (issue 18.1): CPU seconds per simulated second, realtime mode.

Starts the graph as ``monopod launch crater-mars --mode realtime --duration 10`` does (the
recorder and the viz node included, :class:`monopod_bringup.launch.Graph`), samples every
node process's CPU time (user + system, ``psutil``, threads included) at 20 Hz and reports,
per node, the CPU time over the simulator's tick loop divided by the simulated time of that
window (its wall length times the loop's pace from the simulator's summary line). The window runs from the simulator's ``running ...`` log line (plus 0.5 s, after
its start-up) to its ``finished``/``run ended`` line; start-up (imports, numba cache
loading, the controller's warm-up) and the recorder's closing of the bag are not counted.
In realtime mode simulated time advances with the wall clock unless the simulator falls
behind (its late-tick count is printed).

Targets (issue 18): controller <= 0.10 core, simulator <= 0.25, recorder <= 0.10,
viz <= 0.05. ``monopod launch`` runs the viz node in the recorder's process (one delivery of
each sensor message to both, :func:`monopod_bringup.graph_nodes.graph_nodes`), so that process
is measured against the sum, 0.15. Prints one line per process and run, then min / median /
max over the runs.

Run: ``python benchmarks/bench_node_cpu.py [--runs 3] [--duration 10] [--scenario crater-mars]``
(runs one after another in domain ``ROS_DOMAIN_ID``, default 60; loopback DDS).
"""
from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import psutil

from monopod_bringup import launch
from monopod_sim import scenario

TARGETS = {"controller": 0.10, "simulator": 0.25, "recorder": 0.10, "viz": 0.05}
HOSTED = {"recorder": "viz"}
"""Process role -> the node it also runs (its target adds to the role's)."""
SAMPLE_PERIOD_S = 0.05
START_SKIP_S = 0.5
RUN_START = re.compile(r"\[monopod_sim\]: running ")
RUN_END = re.compile(r"\[monopod_sim\]: (finished|run ended|interrupted)")
LATE = re.compile(r"(\d+) of (\d+) ticks late")
PACE = re.compile(r"t=([\d.]+) s after ([\d.]+) s wall")


def _cpu(proc: psutil.Process) -> float | None:
    try:
        t = proc.cpu_times()
        return t.user + t.system
    except (psutil.NoSuchProcess, psutil.AccessDenied):
        return None


def run_once(sc: scenario.Scenario, tmp: Path, domain: int) -> tuple[dict[str, float], str]:
    """One realtime launch; (CPU cores per node over the tick loop, the simulator's summary)."""
    files = launch.write_params(sc, tmp, "realtime", record=True)
    graph = launch.Graph(files, launch.graph_env(domain, files.log_dir, files.heartbeat_dir),
                         sensor_rate_hz=sc.sensors.rate_hz)
    files.log_dir.mkdir(exist_ok=True)
    log_path = tmp / "graph.log"
    with open(log_path, "w") as log:
        graph.start(True, stdout=log, stderr=subprocess.STDOUT)
    procs = {name: psutil.Process(p.pid) for name, p in graph.processes.items()}
    samples: list[tuple[float, dict[str, float | None]]] = []
    t_start = t_end = None
    deadline = time.monotonic() + sc.duration_s + 180.0
    try:
        while time.monotonic() < deadline:
            now = time.monotonic()
            samples.append((now, {name: _cpu(p) for name, p in procs.items()}))
            text = log_path.read_text(errors="replace")
            if t_start is None and RUN_START.search(text):
                t_start = now + START_SKIP_S
            if t_start is not None and RUN_END.search(text):
                t_end = now
                break
            if graph.processes["simulator"].poll() is not None:
                break
            time.sleep(SAMPLE_PERIOD_S)
    finally:
        graph.stop()
    text = log_path.read_text(errors="replace")
    summary = next((line for line in text.splitlines() if RUN_END.search(line)), "no summary")
    if t_start is None or t_end is None or t_end - t_start < 1.0:
        tail = "\n".join(text.splitlines()[-15:])
        raise RuntimeError(f"the run did not reach its tick loop or end: {summary}\n{tail}")
    first = next(s for t, s in samples if t >= t_start)
    t_first = next(t for t, s in samples if t >= t_start)
    last = samples[-1][1]
    # Simulated seconds of the window: its wall length at the loop's mean pace (below 1x
    # real time when the simulator could not keep up).
    pace = PACE.search(summary)
    window = (t_end - t_first) * (min(1.0, float(pace.group(1)) / float(pace.group(2)))
                                  if pace else 1.0)
    cores = {}
    for name in procs:
        if first[name] is None or last[name] is None:
            continue
        cores[name] = (last[name] - first[name]) / window
    return cores, summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--scenario", default="crater-mars")
    args = parser.parse_args()
    domain = int(os.environ.get("ROS_DOMAIN_ID", "60"))
    sc = scenario.load(args.scenario).replace(duration_s=args.duration)
    print(f"CPU per node [core = CPU s per simulated s], {args.scenario} realtime "
          f"{args.duration:g} s, recorder + viz as monopod launch starts them; "
          f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.1f}")
    results: dict[str, list[float]] = {}
    for run in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            cores, summary = run_once(sc, Path(tmp), domain)
        late = LATE.search(summary)
        print(f"run {run + 1}: " + ", ".join(f"{n} {c:.3f}" for n, c in cores.items())
              + (f"  (simulator: {late.group(1)} of {late.group(2)} ticks late)" if late else
                 f"  ({summary.strip()[-80:]})"), flush=True)
        for name, c in cores.items():
            results.setdefault(name, []).append(c)
    print("process       min    median  max    target")
    for name, values in results.items():
        target = TARGETS.get(name)
        label = name
        if name in HOSTED and HOSTED[name] not in results:
            target += TARGETS[HOSTED[name]]
            label = f"{name}+{HOSTED[name]}"
        print(f"{label:<13} {min(values):.3f}  {statistics.median(values):.3f}   "
              f"{max(values):.3f}  {'<= %.2f' % target if target else '-'}"
              + ("" if target is None or statistics.median(values) <= target else "  MISSED"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
