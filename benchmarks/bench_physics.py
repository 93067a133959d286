"""Physics engine speed and accuracy.

(a) Real-time factor on one core for 30 s of hopping on the crater under Mars gravity
    (``crater-mars``), closed loop through the headless runner and open loop; best of
    ``REPEATS`` runs, since other jobs may share the machine. Target >= 1000x. The closed
    and open-loop runs alternate, and their ratio (what the controller costs against the
    physics) is printed per pair: a load change hits both runs of a pair alike, so the ratio
    holds on a busy machine where the factors themselves do not. Target >= 0.8.
(b) The same plant integrated by ``monopod_sim.reference`` (scipy solve_ivp with events):
    speed of RK45 / LSODA at the engine's accuracy, and the accuracy of every integrator
    against the Radau rtol 1e-10 reference, over the first ``ACCURACY_TICKS`` ticks.

Run: ``.venv/bin/python benchmarks/bench_physics.py``
"""
from __future__ import annotations

import os
import statistics
import time

import numpy as np

from monopod_sim import engine, reference, scenario
from monopod_msgs_py.sensors import SensorNoise
from monopod_sim.plant import Plant
from monopod_bringup.runner import run

REPEATS = 5
TARGET_RT = 1000.0
TARGET_RATIO = 0.8   # closed-loop speed against open loop: the controller's share
OPEN_LOOP_COMMAND = (0.08, -1.0)  # gamma_td [rad], tau_s [N m]: hops ~24 s before falling
ACCURACY_TICKS = 1000
BASELINES = (("RK45", 1e-9, 1e-11), ("LSODA", 1e-9, 1e-11))
POSITION = [engine.TRUTH_FIELDS.index("x"), engine.TRUTH_FIELDS.index("y")]


def _one_core() -> None:
    """Pin to one CPU so the figure is a single-core one."""
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})


def realtime(sc: scenario.Scenario, commands: dict[str, tuple[float, float] | None]
             ) -> dict[str, tuple]:
    """REPEATS runner runs per entry of ``commands`` (label: open-loop command or None for
    closed loop), the entries alternating. Per label: real-time factors (run loop wall time,
    run loop CPU time, the whole run's CPU time: setup, loop, stride table), status,
    simulated seconds and strides."""
    for cmd in commands.values():
        run(sc.replace(duration_s=0.5), open_loop=cmd)  # compile / load the numba cache
    out = {label: ([], [], [], None) for label in commands}
    for _ in range(REPEATS):
        for label, cmd in commands.items():
            loop, loop_cpu, whole, _ = out[label]
            cpu0 = time.thread_time()
            result = run(sc, open_loop=cmd)
            whole.append(result.truth[-1, 0] / (time.thread_time() - cpu0))
            loop.append(result.truth[-1, 0] / result.wall_s)
            loop_cpu.append(result.truth[-1, 0] / result.cpu_s)
            out[label] = (loop, loop_cpu, whole, result)
    return {label: (loop, loop_cpu, whole, r.status, float(r.truth[-1, 0]), len(r.strides))
            for label, (loop, loop_cpu, whole, r) in out.items()}


def _spread(factors: list[float]) -> str:
    f = sorted(factors)
    return f"min {f[0]:.0f} / median {statistics.median(f):.0f} / max {f[-1]:.0f}"


def plant_for(sc: scenario.Scenario) -> Plant:
    """A fresh noiseless open-loop plant of the scenario."""
    params = sc.plant_params()
    params = type(params)(params.robot, params.gravity_mps2, params.contact, params.driver,
                          params.thresholds, SensorNoise.noiseless(), params.integrator)
    plant = Plant(params, sc.build_terrain(), sc.initial, seed=sc.seed)
    plant.set_command(*OPEN_LOOP_COMMAND)
    return plant


def engine_window(sc: scenario.Scenario) -> tuple[np.ndarray, float]:
    """Truth and best wall time of the engine over the accuracy window."""
    best, truth = np.inf, None
    for _ in range(REPEATS):
        plant = plant_for(sc)
        t0 = time.perf_counter()
        truth = plant.advance(ACCURACY_TICKS, stop_on_decision=False).truth
        best = min(best, time.perf_counter() - t0)
    return truth, best


def main() -> None:
    _one_core()
    sc = scenario.load("crater-mars")
    print(f"== (a) real-time factor, crater-mars, {sc.duration_s:.0f} s simulated, one core, "
          f"best of {REPEATS} ==")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    closed, opened = "closed loop (x-MP, runner)", "open loop"
    figures = realtime(sc, {closed: None, opened: OPEN_LOOP_COMMAND})
    for label, (loop, loop_cpu, whole, status, t_sim, strides) in figures.items():
        rt = max(loop)
        flag = "OK" if rt >= TARGET_RT else f"below the {TARGET_RT:.0f}x target"
        print(f"  {label:28s} {rt:8.0f}x real time  ({status}, {t_sim:.1f} s, "
              f"{strides} strides)  {flag}")
        print(f"  {'':28s} run loop, wall: {_spread(loop)}")
        print(f"  {'':28s} run loop, CPU time: {_spread(loop_cpu)}")
        print(f"  {'':28s} whole run (setup, loop, stride table), CPU time: {_spread(whole)}")
    for what, column in (("wall", 0), ("CPU time", 1)):
        ratios = [c / o for c, o in zip(figures[closed][column], figures[opened][column])]
        best = max(figures[closed][column]) / max(figures[opened][column])
        flag = "OK" if statistics.median(ratios) >= TARGET_RATIO else \
            f"below the {TARGET_RATIO:.2f} target"
        print(f"  closed / open loop speed, run loop {what}: per pair "
              f"{' / '.join(f'{r:.2f}' for r in sorted(ratios))} (median "
              f"{statistics.median(ratios):.2f}), best runs {best:.2f}  {flag}")

    print(f"\n== (b) vs solve_ivp, open loop {OPEN_LOOP_COMMAND}, first {ACCURACY_TICKS} ticks "
          f"({ACCURACY_TICKS / 1000:.1f} s) ==")
    ref = reference.simulate(plant_for(sc), ACCURACY_TICKS)
    print(f"  reference Radau rtol {reference.REFERENCE_RTOL:g}: {ref.wall_s:.1f} s wall, "
          f"{ref.n_rhs} rhs calls")
    truth, wall = engine_window(sc)
    rows = [("engine DOPRI5 (numba)", sc.integrator.rtol, wall,
             np.max(np.abs(truth[:, POSITION] - ref.truth[:, POSITION])))]
    for method, rtol, atol in BASELINES:
        r = reference.simulate(plant_for(sc), ACCURACY_TICKS, method, rtol, atol)
        rows.append((f"solve_ivp {method}", rtol, r.wall_s,
                     np.max(np.abs(r.truth[:, POSITION] - ref.truth[:, POSITION]))))
    print(f"  {'integrator':24s} {'rtol':>7s} {'wall [s]':>9s} {'RT factor':>10s} "
          f"{'slower':>8s} {'max |body pos - ref| [m]':>26s}")
    for name, rtol, w, err in rows:
        print(f"  {name:24s} {rtol:7.0e} {w:9.4f} {ACCURACY_TICKS / 1000 / w:10.1f} "
              f"{w / wall:7.0f}x {err:26.2e}")


if __name__ == "__main__":
    main()
