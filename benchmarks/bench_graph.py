"""The node graph at 1 kHz: lockstep speed, and real time measured as an integrator would.

* **lockstep**: simulated seconds per wall second of fig4-mars-rough (target >= 1.5x real
  time), with the EventsExecutor and the SingleThreadedExecutor in both nodes.
* **realtime**: ``monopod launch crater-mars --mode realtime --duration 30`` exactly as a user
  runs it (recorder and viz as launch starts them), and the same with ``--hardware mock``,
  each under load (one busy-loop process per core) and without it, three runs each
  (min / median / max). Who measures what:

  - *receiver* (an independent subscriber process of its own, ``bench_receiver``, in
    SCHED_FIFO at the controller's priority as a time-critical consumer would run; not the
    simulator's self-count): the arrival time of every sensor message, as its middleware
    received it (``received_timestamp``). A tick is received when its three messages are; tick k is
    on time when it arrives within 2 ms of its period, i.e. of ``t0 + k * period`` on the
    receiver's clock, t0 its best (earliest) arrival relative to the grid. Share of the run's
    ticks on time (missing ones count as late; target >= 99.9 % under load, >= 99.99 % quiet).
    Tick -> command latency: arrival of each stride command minus the arrival of the liftoff
    tick it is stamped with (p99 target < 5 ms).
  - *launch* (its exit code): 0 = the run finished and the recorded bag has every tick.
  - *truth* (the bag's ``/monopod/ground_truth`` for the simulator, the mock's apexes from its
    report): apex forward speed (centre of mass) and clearance of every stride after stride
    10 within the bands (+-0.05 m/s, +-0.02 m; the mock +-0.03 m/s).
  - *sender* (for comparison only): the simulator's count of its own late ticks, the
    driver's late wall ticks and its command latency on its own clock.

Run: ``python benchmarks/bench_graph.py [--runs 3] [--duration 30] [--cases ...]``
(domains from ``MONOPOD_BENCH_DOMAIN_BASE``, default 50; loopback DDS). On a machine shared
with other work the figures are that machine's, loaded or not.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from monopod_msgs_py.cdr import stamp_ns
from monopod_bringup import launch, supervisor
from monopod_msgs_py import topics
from monopod_sim import scenario

LOCKSTEP_S = 10.0
REALTIME_S = 30.0
REALTIME_SCENARIO = "crater-mars"
ON_TIME_NS = 2_000_000
RECEIVER_PRIORITY = launch.CONTROL_RT_PRIORITY    # the seat of a time-critical consumer
AFTER_STRIDE = 10
SPEED_BAND_MPS, CLEARANCE_BAND_M, MOCK_SPEED_BAND_MPS = 0.05, 0.02, 0.03
DOMAIN_BASE = int(os.environ.get("MONOPOD_BENCH_DOMAIN_BASE", "50"))
CASES = ("sim-loaded", "mock-loaded", "sim-quiet", "mock-quiet")
READY = "receiver: ready"
RECEIVER_DEPTH = 40_000
RECEIVER_POLL_S = 0.005


# --- the receiver (its own process: ``bench_graph.py --receiver OUT``) ---------------------
def receiver(out: str) -> int:
    """Record (arrival, stamp) of every sensor message and each stride command until SIGINT."""
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.node import Node
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import Imu, JointState
    from monopod_msgs_py.rt_sched import set_realtime_priority

    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)
    node = Node("bench_receiver")
    # Room for the whole run: the arrival times are the middleware's, so the samples may wait
    # in the reader's history until taken (and a full history would lose them).
    qos = dataclasses.replace(topics.SENSOR_QOS, depth=RECEIVER_DEPTH).profile()
    got: dict[str, list] = {t.name: [] for t in topics.SENSOR_TOPICS}
    commands: list = []
    subs = [(node.create_subscription(cls, t.name, lambda _: None, qos, raw=True), got[t.name])
            for cls, t in zip((WrenchStamped, JointState, Imu), topics.SENSOR_TOPICS)]
    subs.append((node.create_subscription(JointState, topics.STRIDE_COMMAND.name,
                                          lambda _: None, topics.STRIDE_COMMAND.qos.profile(),
                                          raw=True), commands))
    print(f"receiver: {set_realtime_priority(RECEIVER_PRIORITY)}", file=sys.stderr, flush=True)
    print(READY, flush=True)
    # No executor: every few ms, take what arrived. Arrival = the middleware's reception time
    # of the sample (``received_timestamp``, system clock), not when this loop takes it, so
    # the receiver's own pace does not date the ticks. Raw: the stamp is read from the bytes.
    while True:
        last = bool(stop)
        for sub, rows in subs:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, True)) is not None:
                    data, info = taken
                    rows.append((info["received_timestamp"], stamp_ns(data),
                                 data if rows is commands else None))
        if last:
            break
        time.sleep(RECEIVER_POLL_S)
    from rclpy.serialization import deserialize_message
    rows = []
    for arrival, stamp, data in commands:
        msg = deserialize_message(data, JointState)
        rows.append((arrival, stamp, int(round(msg.position[1]))))
    np.savez(out, commands=np.array(rows, dtype=np.int64).reshape(-1, 3),
             **{f"t{i}": np.array([r[:2] for r in got[t.name]], dtype=np.int64).reshape(-1, 2)
                for i, t in enumerate(topics.SENSOR_TOPICS)})
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# --- what the receiver saw -------------------------------------------------------------------
def receiver_figures(rec: dict, first_ns: int, n_ticks: int, period_ns: int) -> dict:
    """On-time share and tick -> command latency from the receiver's arrivals."""
    never = np.iinfo(np.int64).max
    arrival = np.zeros(n_ticks, dtype=np.int64)
    for i in range(len(topics.SENSOR_TOPICS)):
        rows = rec[f"t{i}"]
        k = (rows[:, 1] - first_ns + period_ns // 2) // period_ns
        keep = (k >= 0) & (k < n_ticks)
        first = np.full(n_ticks, never, dtype=np.int64)
        np.minimum.at(first, k[keep], rows[keep, 0])
        arrival = np.maximum(arrival, first)            # a tick is in when all three are
    received = arrival != never
    grid = np.arange(n_ticks, dtype=np.int64) * period_ns
    rel = arrival[received] - grid[received]
    late = rel - rel.min() if rel.size else rel
    on_time = int(np.count_nonzero(late <= ON_TIME_NS))
    cmds = rec["commands"]
    cmds = cmds[cmds[:, 2] >= 2]                 # stride 1 is sent before any tick
    k = (cmds[:, 1] - first_ns + period_ns // 2) // period_ns
    ok = (k >= 0) & (k < n_ticks)
    ok[ok] &= received[k[ok]]
    latency = (cmds[ok, 0] - arrival[k[ok]]) / 1e6
    return {"on_time_pct": 100.0 * on_time / max(n_ticks, 1),
            "received": int(received.sum()), "ticks": n_ticks,
            "late_p99_ms": float(np.percentile(late, 99)) / 1e6 if late.size else float("nan"),
            "late_max_ms": float(late.max()) / 1e6 if late.size else float("nan"),
            "latency_p99_ms": float(np.percentile(latency, 99)) if latency.size else float("nan"),
            "latency_median_ms": float(np.median(latency)) if latency.size else float("nan"),
            "commands": int(latency.size)}


# --- the robot's side, after the run ---------------------------------------------------------
def sim_strides(bag: Path, sc: scenario.Scenario) -> list[tuple[float, float]]:
    """(apex forward speed of the centre of mass, apex clearance) per flight, from the bag's
    ground truth (body) and joint states (the leg, for the foot's share of the momentum)."""
    from monopod_bag import BagReader
    r = sc.robot
    share = r.foot_mass_kg / (r.body_mass_kg + r.foot_mass_kg)
    rule = sc.contact_thresholds
    terrain = sc.build_terrain()
    with BagReader(bag) as reader:
        truth = {}
        for m in reader.raw_messages([topics.GROUND_TRUTH.name]):
            odo = reader.decode(m)
            truth[stamp_ns(m.data)] = (odo.pose.pose.position.x, odo.pose.pose.position.z,
                                       odo.twist.twist.linear.x)
        leg = {}
        for m in reader.raw_messages([topics.JOINT_STATES.name]):
            if stamp_ns(m.data) in truth:
                js = reader.decode(m)
                leg[stamp_ns(m.data)] = (*js.position, *js.velocity)
        force = sorted((stamp_ns(m.data), reader.decode(m).wrench.force.z)
                       for m in reader.raw_messages([topics.FOOT_FORCE.name]))
    # Flights by the contract's contact rule on the recorded force (as driver and controller).
    flights, contact, start = [], True, None
    for ns, f in force:
        if contact and f < rule.liftoff_N:
            contact, start = False, ns
        elif not contact and f >= rule.touchdown_N:
            contact = True
            flights.append((start, ns))
    out = []
    for a, b in flights:
        samples = [ns for ns in truth if a <= ns < b and ns in leg]
        if not samples:
            continue
        k = max(samples, key=lambda ns: truth[ns][1])
        x, y, vx = truth[k]
        gamma, length, gamma_rate, length_rate = leg[k]
        foot_vx = vx + length_rate * np.sin(gamma) + length * np.cos(gamma) * gamma_rate
        out.append((vx + share * (foot_vx - vx), y - float(terrain.height(np.array([x]))[0])))
    return out


def bands(strides: list[tuple[float, float]], sc: scenario.Scenario, speed_band: float) -> dict:
    """Largest errors after stride :data:`AFTER_STRIDE`, and whether they are in the bands."""
    later = np.array(strides[AFTER_STRIDE:]).reshape(-1, 2)
    if not later.size:
        return {"strides": 0, "speed_err": float("nan"), "clearance_err": float("nan"),
                "in_bands": False}
    dv = float(np.abs(later[:, 0] - sc.controller["speed_mps"]).max())
    dc = float(np.abs(later[:, 1] - sc.controller["clearance_m"]).max())
    return {"strides": len(later), "speed_err": dv, "clearance_err": dc,
            "in_bands": dv <= speed_band and dc <= CLEARANCE_BAND_M}


# --- one run -----------------------------------------------------------------------------------
def realtime_run(hardware: str, domain: int, duration: float) -> dict:
    sc = scenario.load(REALTIME_SCENARIO).replace(duration_s=duration)
    period = round(1e9 / sc.sensors.rate_hz)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        env = launch.graph_env(domain, tmp / "receiver-log")
        rec_file = tmp / "receiver.npz"
        recv = subprocess.Popen([sys.executable, __file__, "--receiver", str(rec_file)],
                                env=env, stdout=subprocess.PIPE, text=True)
        try:
            assert recv.stdout.readline().strip() == READY, "receiver did not start"
            out = tmp / "run"
            cmd = [sys.executable, "-m", "monopod_tools.cli", "launch", REALTIME_SCENARIO,
                   "--duration", str(duration), "--domain-id", str(domain), "--out", str(out)]
            cmd += ["--mode", "realtime"] if hardware == "sim" else ["--hardware", "mock"]
            with (tmp / "launch.log").open("w") as log:
                code = subprocess.run(cmd, env=env, stdout=log, stderr=subprocess.STDOUT,
                                      timeout=duration * 10 + 300).returncode
        finally:
            recv.send_signal(signal.SIGINT)
            recv.wait(60)
        text = (tmp / "launch.log").read_text()
        rec = dict(np.load(rec_file))
        if hardware == "sim":
            status = supervisor.sim_status(out / "log" / "monopod_sim.status.json")
            first, n = 0, int(status.get("ticks", 0))
            if not status:
                raise RuntimeError("the simulator wrote no status:\n" + text[-3000:])
            sender = {"sender_late_ticks": status.get("late_ticks", -1)}
            strides = sim_strides(out / "bag", sc) if (out / "bag").is_dir() else []
            robot = bands(strides, sc, SPEED_BAND_MPS)
        else:
            report = supervisor.sim_status(out / "log" / "monopod_driver.report.json")
            if not report:
                raise RuntimeError("the driver wrote no report:\n" + text[-3000:])
            first, n = int(report["origin_ns"]), int(report["ticks"])
            lat = np.array(report["latency_ns"]) / 1e6
            sender = {"sender_late_ticks": report["late_wall_ticks"],
                      "sender_latency_p99_ms": float(np.percentile(lat, 99)) if lat.size
                      else float("nan"), "safe_holds": report["safe_holds"]}
            strides = [(a[2], a[3]) for a in report["apexes"][1:]]     # after the release
            robot = bands(strides, sc, MOCK_SPEED_BAND_MPS)
    if n == 0:
        n = max((int(rec[f"t{i}"][:, 1].max() - first) // period + 1
                 for i in range(3) if rec[f"t{i}"].size), default=0)
    lines = [ln for ln in text.splitlines()
             if ln.startswith("monopod launch: ") and "ROS_DOMAIN_ID" not in ln]
    return {"exit": code, "outcome": lines[-1] if lines else "?",
            **receiver_figures(rec, first, n, period), **sender, **robot}


def busy_loops(n: int) -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", "while 1: pass"]) for _ in range(n)]


def realtime_case(case: str, runs: int, duration: float, domain: int) -> list[dict]:
    hardware, load = case.split("-")
    out = []
    for r in range(runs):
        loops = busy_loops(os.cpu_count() or 1) if load == "loaded" else []
        try:
            before = os.getloadavg()[0]
            res = realtime_run(hardware, domain + r, duration)
        finally:
            for p in loops:
                p.kill()
                p.wait()
        out.append(res)
        print(f"realtime {case:11s} run {r + 1}: receiver: {res['on_time_pct']:.3f} % of "
              f"{res['ticks']} ticks on time ({res['received']} received, late p99 "
              f"{res['late_p99_ms']:.2f} ms, max {res['late_max_ms']:.1f} ms), tick->command "
              f"p99 {res['latency_p99_ms']:.2f} ms (median {res['latency_median_ms']:.2f}, "
              f"{res['commands']} commands); launch: exit {res['exit']}; truth: "
              f"{res['strides']} strides after {AFTER_STRIDE}, speed err "
              f"{res['speed_err']:.3f} m/s, clearance err {res['clearance_err']:.3f} m, "
              f"in bands {res['in_bands']}; sender: {res['sender_late_ticks']} late ticks"
              + (f", latency p99 {res['sender_latency_p99_ms']:.2f} ms, "
                 f"{res['safe_holds']} safe holds" if hardware == "mock" else "")
              + f" (load avg {before:.1f})", flush=True)
        if res["exit"] != 0:
            print(f"  {res['outcome']}", flush=True)
    return out


def summary(case: str, runs: list[dict]) -> None:
    target = ">= 99.99" if case.endswith("quiet") else ">= 99.9"
    for key, label, goal in (("on_time_pct", "ticks on time at the receiver [%]", target),
                             ("latency_p99_ms", "p99 tick->command at the receiver [ms]", "< 5"),
                             ("exit", "launch exit code (0 = bag complete)", "0"),
                             ("speed_err", "truth: max speed error after stride 10 [m/s]",
                              f"<= {MOCK_SPEED_BAND_MPS if case.startswith('mock') else SPEED_BAND_MPS}"),
                             ("clearance_err", "truth: max clearance error [m]",
                              f"<= {CLEARANCE_BAND_M}")):
        v = np.sort([r[key] for r in runs])
        print(f"realtime {case:11s} {label}: min {v[0]:.3f} / median {np.median(v):.3f} / "
              f"max {v[-1]:.3f} (target {goal})")
    print(f"realtime {case:11s} robot in the bands after stride {AFTER_STRIDE}: "
          f"{sum(r['in_bands'] for r in runs)} of {len(runs)} runs")


# --- lockstep ----------------------------------------------------------------------------------
def lockstep(executor: str, domain: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sc = scenario.load("fig4-mars-rough").replace(duration_s=LOCKSTEP_S)
        files = launch.write_params(sc, tmp, "lockstep", record=False, executor=executor,
                                    wait_for_subscribers=1)
        text = files.control_params.read_text().replace(
            "ros__parameters:\n", f"ros__parameters:\n    executor: {executor}\n")
        files.control_params.write_text(text)
        graph = launch.Graph(files, launch.graph_env(domain, tmp))
        log = tmp / "graph.log"
        with log.open("w") as f:
            graph.start(record=False, stdout=f, stderr=subprocess.STDOUT)
        try:
            graph.wait(LOCKSTEP_S * 10 + 120)
        finally:
            graph.stop()
        m = re.search(r"\(([\d.]+)x real time\)", log.read_text())
    return float(m.group(1)) if m else float("nan")


def headless_reference(duration: float) -> dict:
    """The bands of the same scenario run headless (no graph, no timing): what the robot
    does when every command is on time."""
    from monopod_bringup import metrics, runner
    sc = scenario.load(REALTIME_SCENARIO).replace(duration_s=duration)
    rows = metrics.stride_table(runner.run(sc), sc.build_terrain())
    return bands([(r["apex_forward_speed"], r["apex_clearance"]) for r in rows], sc,
                 SPEED_BAND_MPS)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--receiver", help=argparse.SUPPRESS)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=REALTIME_S)
    ap.add_argument("--cases", nargs="*", choices=CASES, default=list(CASES))
    ap.add_argument("--no-lockstep", action="store_true")
    args = ap.parse_args()
    if args.receiver:
        return receiver(args.receiver)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    if not args.no_lockstep:
        for i, executor in enumerate(("events", "single_threaded")):
            speed = lockstep(executor, DOMAIN_BASE + i)
            print(f"lockstep  {executor:16s} {speed:.2f}x real time (target >= 1.5)",
                  flush=True)
    print(f"realtime: {REALTIME_SCENARIO}, {args.duration:g} s, {args.runs} runs a case; "
          f"'loaded' = one busy-loop process per core beside the graph. receiver = an "
          f"independent subscriber (SCHED_FIFO {RECEIVER_PRIORITY}): arrival times; launch = "
          f"its exit code (bag complete); truth = ground truth / the mock's apexes; sender = "
          f"the robot side's own counts, for comparison", flush=True)
    ref = headless_reference(args.duration)
    print(f"reference: the same run headless: speed err {ref['speed_err']:.3f} m/s, clearance "
          f"err {ref['clearance_err']:.3f} m after stride {AFTER_STRIDE}, in bands "
          f"{ref['in_bands']}", flush=True)
    results = {}
    for c, case in enumerate(args.cases):
        results[case] = realtime_case(case, args.runs, args.duration,
                                      DOMAIN_BASE + 10 + 10 * c)
    for case, runs in results.items():
        summary(case, runs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
