"""The controller node drives the template hardware driver's mock robot in real time.

Epoch stamps, +-0.5 ms of stamp jitter, 1 % of ticks dropped and a few IMU messages sent after
the next tick's: the robot must hop within +-0.1 m/s of the commanded 0.6 m/s for 10 s, with
the checked-in params file (config/mars.yaml) as the only configuration.
"""
from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from monopod_bag import BagReader
from monopod_bringup import launch
from monopod_bringup.params_files import CONFIG_DIR
from monopod_msgs_py import convert, topics
from processes import stop, wait_for_log

_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 10, _BASE + 20))
DURATION_S = 10.0
SPEED_MPS = 0.6


@pytest.fixture(scope="module")
def mock_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mock")
    params = str(CONFIG_DIR / "mars.yaml")
    env = launch.graph_env(next(_DOMAINS), tmp)
    report = tmp / "report.json"
    driver_args = [f"monopod_driver:{k}:={v}" for k, v in (
        ("duration_s", DURATION_S), ("stamps.origin", "epoch"), ("stamps.jitter_s", 0.0005),
        ("stamps.drop_probability", 0.01), ("stamps.late_probability", 0.002),
        ("seed", 5), ("report_file", report))]
    logs = {name: (tmp / f"{name}.log").open("w") for name in ("recorder", "controller",
                                                              "driver")}
    procs = {
        "recorder": subprocess.Popen(launch.node_command(
            launch.RECORD_MODULE, "-p", f"output:={tmp / 'bag'}", "-p",
            f'topics:=["{topics.DIAGNOSTICS.name}", "{topics.STRIDE_COMMAND.name}"]'),
            env=env, stdout=logs["recorder"], stderr=subprocess.STDOUT),
        # SCHED_FIFO as monopod launch runs it beside a real-time driver: on a loaded machine a
        # normal-priority controller is starved for longer than its sensor queues hold.
        "controller": subprocess.Popen(launch.node_command(
            launch.CONTROL_MODULE, "--params-file", params, "-p",
            f"realtime_priority:={launch.CONTROL_RT_PRIORITY}"), env=env,
            stdout=logs["controller"], stderr=subprocess.STDOUT),
    }
    # The recorder's subscriptions are up before the run starts (its diagnostics are counted).
    wait_for_log(tmp / "recorder.log", "recording ", 120.0,
                 alive=lambda: procs["recorder"].poll() is None)
    procs["driver"] = subprocess.Popen(
        launch.node_command(launch.DRIVER_MODULE, "--params-file", params,
                            *itertools.chain.from_iterable(("-p", a) for a in driver_args)),
        env=env, stdout=logs["driver"], stderr=subprocess.STDOUT)
    try:
        driver_code = procs["driver"].wait(180)
    finally:
        codes = {name: stop(p, 20) for name, p in procs.items()}
        for f in logs.values():
            f.close()
    text = {name: (tmp / f"{name}.log").read_text() for name in logs}
    tails = {name: "\n".join(t.splitlines()[-6:]) for name, t in text.items()}
    assert driver_code == 0 and codes["controller"] == 0, (driver_code, codes, tails)
    return json.loads(report.read_text()), text, tmp / "bag"


def test_mock_robot_hops_on_command_with_real_stamps(mock_run):
    report, text, _ = mock_run
    apexes = np.array(report["apexes"])           # t, x, CoM forward speed, body height
    speeds = apexes[1:, 2]                        # after the release apex
    assert report["status"] == "done" and apexes[-1, 0] >= DURATION_S - 0.5
    assert len(speeds) >= 25
    error = np.abs(speeds - SPEED_MPS).max()
    ticks = report["ticks"]
    print(f"\nmock robot, 10 s real time: {len(speeds)} apexes, speed error max "
          f"{error:.3f} m/s (mean {np.mean(speeds):.3f}), ticks {ticks}, dropped "
          f"{report['dropped']}, sent late {report['sent_late']}, commands "
          f"{report['commands_received']} for {report['decisions']} decisions, late "
          f"{report['late_commands']}, unanswered {report['unanswered']}, safe holds "
          f"{report['safe_holds']}, latency median "
          f"{np.median(report['latency_ns']) / 1e6:.2f} ms max "
          f"{max(report['latency_ns']) / 1e6:.2f} ms")
    assert error <= 0.1, speeds
    assert 0.004 * ticks <= report["dropped"] <= 0.02 * ticks
    assert report["origin_ns"] > 1_600_000_000 * 10**9          # epoch stamps
    # Every decision answered; how late depends on the machine's load (reported above).
    # (the last decision may come as the run ends)
    assert report["unanswered"] <= 2 and report["commands_received"] >= report["decisions"] - 1
    assert "time base broken" not in text["controller"]
    assert "released: tick 0" in text["driver"]


def test_both_nodes_publish_diagnostics(mock_run):
    report, _, bag = mock_run
    with BagReader(bag) as reader:
        messages = list(reader.raw_messages([topics.DIAGNOSTICS.name]))
        arrays = [reader.decode(m) for m in messages]
    # On the driver's (epoch) clock, inside the run: never the wall clock before tick 0 or
    # after the last tick (+ the 0.5 ms stamp jitter).
    origin, last = report["origin_ns"], report["origin_ns"] + round(DURATION_S * 1e9)
    stamps = [a.header.stamp.sec * 10**9 + a.header.stamp.nanosec for a in arrays]
    assert all(origin - 500_000 <= ns <= last + 500_000 for ns in stamps), (origin, stamps[:3])
    statuses = {}
    for message, array in zip(messages, arrays):
        for status in array.status:
            statuses.setdefault(status.name, []).append(
                {kv.key: kv.value for kv in status.values} | {
                    "stamp_ns": convert.time_to_ns(array.header.stamp),
                    "received_ns": message.publish_time_ns})
    for name in ("monopod_control: sensors", "monopod_control: time base",
                 "monopod_control: estimator", "monopod_driver: sensors",
                 "monopod_driver: commands"):
        assert name in statuses, sorted(statuses)
    # About one per second over the run, with the figures the contract names.
    assert len(statuses["monopod_control: sensors"]) >= 0.7 * DURATION_S
    sensors = statuses["monopod_control: sensors"]
    assert int(sensors[-1]["ticks_missing"]) > 0                   # the dropped ticks
    # The wall-clock rate is the ticks used per wall second between two reports, here timed
    # by the recorder's receive clock (the mock's stamps are its nominal tick grid, which
    # falls behind the wall clock on a loaded machine; how fast the machine keeps the ticks
    # is the benchmark's business, not this test's), and never far above the nominal 1 kHz
    # (bursts after a stall average out in the median).
    rates = [float(s["rate_hz"]) for s in sensors]
    counted = [(int(b["ticks_used"]) - int(a["ticks_used"])) / ((b["received_ns"]
                                                                - a["received_ns"]) / 1e9)
               for a, b in zip(sensors, sensors[1:])]
    pairs = [(r, c) for r, c in zip(rates[1:], counted) if c > 50]
    assert len(pairs) >= 0.5 * DURATION_S
    assert np.median([r / c for r, c in pairs]) == pytest.approx(1.0, abs=0.05)
    assert np.median([r for r, _ in pairs]) <= 1150
    assert "late" in statuses["monopod_driver: commands"][-1]


def test_launch_bag_check_counts_a_drivers_epoch_ticks_from_its_first(tmp_path):
    """``monopod launch --hardware mock``'s bag check: the driver's ticks carry epoch stamps
    (~1.8e18 ns); launch counts them from the first tick in the driver's report (it once
    counted from 0: ~1.8e12 ticks, and launch never ended)."""
    from monopod_bag import BagWriter
    from monopod_bringup import supervisor
    from monopod_msgs_py.samples import N_SENSOR_FIELDS
    from monopod_sim import scenario as scenario_mod
    sc = scenario_mod.load("crater-mars").replace(duration_s=1.0)
    files = launch.write_params(sc, tmp_path, "realtime", record=True)
    graph = launch.Graph(files, {}, hardware="mock")
    origin, period, n = 1_797_000_000_123_456_789, 1_000_000, 50
    files.log_dir.mkdir(parents=True, exist_ok=True)
    launch.driver_report(files).write_text(json.dumps({"origin_ns": origin, "ticks": n}))
    with BagWriter(files.bag) as bag:
        for t in topics.SENSOR_TOPICS:
            bag.add_topic(t.name, t.ros_type, t.qos)
        for k in range(n):
            msgs = convert.tick_to_msgs(np.zeros(N_SENSOR_FIELDS), (0.0, 0.0))
            for t, msg in zip(topics.SENSOR_TOPICS, msgs):
                msg.header.stamp = convert.ns_to_time(origin + k * period)
                if not (t.name == topics.IMU.name and k == n - 1):   # the last IMU lost
                    bag.write_message(t.name, msg, k + 1, k + 1)
    codes = {"simulator": 0, "controller": 0, "recorder": 0}
    outcome = launch.conclude(graph, None, codes, record=True)
    assert outcome.code == supervisor.EXIT_BAG_INCOMPLETE, outcome
    assert outcome.message.endswith(f"{topics.IMU.name} 1"), outcome
    # the driver's start is the report's, not the bag's: a lost first tick counts too
    launch.driver_report(files).write_text(json.dumps({"origin_ns": origin - period,
                                                       "ticks": n + 1}))
    assert launch.conclude(graph, None, codes, record=True).message.endswith(
        f"{topics.FOOT_FORCE.name} 1, {topics.IMU.name} 2, {topics.JOINT_STATES.name} 1")
    # a driver that wrote no report: from the bag's first stamp
    launch.driver_report(files).unlink()
    assert launch.conclude(graph, None, codes, record=True).code == supervisor.EXIT_BAG_INCOMPLETE


def test_launch_gives_the_mock_driver_real_time_scheduling(tmp_path):
    """The driver, controller and recorder of ``--hardware mock`` get SCHED_FIFO, as the
    simulator's graph in ``--mode realtime`` (whether the run keeps up is the benchmark's
    business: benchmarks/bench_graph.py)."""
    from monopod_sim import scenario as scenario_mod
    sc = scenario_mod.load("crater-mars").replace(duration_s=1.0)
    files = launch.write_params(sc, tmp_path, "realtime", record=True)
    control = files.control_params.read_text()
    assert f"realtime_priority: {launch.CONTROL_RT_PRIORITY}" in control
    graph = launch.Graph(files, {}, hardware="mock", recorder_priority=launch.RECORD_RT_PRIORITY)
    started = {}

    class Recorded:
        def __init__(self, cmd, **_):
            started[cmd[cmd.index("--ros-args") - 1]] = cmd

    import subprocess as sp
    real, sp.Popen = sp.Popen, Recorded
    try:
        graph.start(record=True)
    finally:
        sp.Popen = real
    driver = " ".join(started[launch.DRIVER_MODULE])
    assert f"realtime_priority:={launch.DRIVER_RT_PRIORITY}" in driver
    assert f"report_file:={launch.driver_report(files).resolve()}" in driver
    assert f"realtime_priority:={launch.RECORD_RT_PRIORITY}" in " ".join(
        started[launch.RECORD_MODULE])


def test_mock_launch_bag_spans_its_run_on_the_drivers_clock(tmp_path):
    """``monopod launch --hardware mock``: every message on the driver's epoch clock, stride 1
    (stamped 0 by the contract) logged at tick 0, so the bag spans the run (issue 20)."""
    import sys
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "monopod_tools.cli", "launch", "crater-mars",
                           "--hardware", "mock", "--duration", "3", "--out", str(out),
                           "--domain-id", str(next(_DOMAINS))],
                          capture_output=True, text=True, timeout=600)
    assert "Traceback" not in proc.stdout + proc.stderr
    report = json.loads((out / "log" / f"{launch.DRIVER_NODE}.report.json").read_text())
    origin, last = report["origin_ns"], report["origin_ns"] + (report["ticks"] - 1) * 1_000_000
    assert origin > 1_600_000_000 * 10**9 and report["ticks"] == 3001, report
    with BagReader(out / "bag") as reader:
        times = [m.log_time_ns for m in reader.raw_messages()]
        first_command = next(reader.raw_messages([topics.STRIDE_COMMAND.name])).log_time_ns
    assert min(times) == origin == first_command
    assert last - 50_000_000 <= max(times) <= last + 1_000_000, (max(times) - last)
