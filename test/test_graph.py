"""The ROS 2 node graph: real nodes in separate processes over real (loopback) DDS.

Each test runs its graph in its own ROS_DOMAIN_ID, drawn from
``MONOPOD_GRAPH_DOMAIN_BASE`` .. +19 (default 40..59), so graphs never see each other.
"""
from __future__ import annotations

import itertools
import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from monopod_bag import BagReader
from monopod_bringup import launch, runner
from monopod_control.params import ControllerSetup, from_parameters, to_parameters
from monopod_msgs_py import convert, topics
from monopod_msgs_py.contact_rule import next_in_contact
from monopod_msgs_py.samples import TargetChange
from monopod_sim import scenario as scenario_mod
from processes import SIMULATOR_RUNNING, wait_for_log

SCENARIO = "fig4-mars-rough"
LOCKSTEP_DURATION_S = 4.0      # ~13 strides
GRAPH_TIMEOUT_S = 240.0
SUBPROCESS_TIMEOUT_S = 180     # a hang guard: a node starting on a loaded machine takes ~20 s
_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE, _BASE + 20))


def _scenario(duration_s: float) -> scenario_mod.Scenario:
    return scenario_mod.load(SCENARIO).replace(duration_s=duration_s)


def _commands(bag: Path) -> list:
    with BagReader(bag) as reader:
        return [convert.msg_to_command(reader.decode(m))
                for m in reader.raw_messages([topics.STRIDE_COMMAND.name])]


def _start_graph(graph: launch.Graph, log: Path, record: bool) -> None:
    """Start the graph, logging to ``log``; return once the simulator runs its scenario."""
    with log.open("w") as out:
        graph.start(record=record, stdout=out, stderr=subprocess.STDOUT)
    wait_for_log(log, SIMULATOR_RUNNING, 120.0,
                 alive=lambda: graph.processes["simulator"].poll() is None)


def _sensor_ticks(bag: Path) -> tuple[np.ndarray, np.ndarray]:
    """(rows, applied torque) of every recorded tick, in stamp order."""
    with BagReader(bag) as reader:
        by_topic = {t.name: {} for t in topics.SENSOR_TOPICS}
        for raw in reader.raw_messages([t.name for t in topics.SENSOR_TOPICS]):
            msg = reader.decode(raw)
            by_topic[raw.topic][convert.time_to_ns(msg.header.stamp)] = msg
    stamps = sorted(set.intersection(*(set(d) for d in by_topic.values())))
    msgs = [[by_topic[t.name][ns] for t in topics.SENSOR_TOPICS] for ns in stamps]
    rows = np.array([convert.msgs_to_tick(*m) for m in msgs])
    return rows, np.array([m[1].effort[0] for m in msgs])


@pytest.fixture(scope="module")
def lockstep_bags(tmp_path_factory) -> list[Path]:
    """Two recorded lockstep runs of the same scenario."""
    bags = []
    for run in range(2):
        out = tmp_path_factory.mktemp(f"lockstep{run}")
        graph, codes = launch.launch(_scenario(LOCKSTEP_DURATION_S), out, "lockstep",
                                     record=True, domain_id=next(_DOMAINS))
        assert codes == {"simulator": 0, "controller": 0, "recorder": 0}, codes
        bags.append(graph.files.bag)
    return bags


def test_controller_parameters_round_trip():
    setup = ControllerSetup(target_changes=(TargetChange(1.0, 0.5, None),
                                            TargetChange(2.0, None, 0.3)))
    params = to_parameters(setup)
    assert math.isnan(params["controller.xmp.stance_torque_limit_Nm"])   # None -> NaN
    assert from_parameters(params) == setup


def test_graph_hops_and_tracks_on_mars_rough(lockstep_bags):
    sc = _scenario(LOCKSTEP_DURATION_S)
    assert max(c.stride for c in _commands(lockstep_bags[0])) >= 11
    terrain = sc.build_terrain()
    with BagReader(lockstep_bags[0]) as reader:
        truth = np.array([[convert.time_to_seconds(m.header.stamp), m.pose.pose.position.x,
                           m.pose.pose.position.z, m.twist.twist.linear.x,
                           m.twist.twist.linear.z]
                          for m in map(reader.decode,
                                       reader.raw_messages([topics.GROUND_TRUTH.name]))])
    # Apex of each flight: where the vertical velocity turns from up to down.
    k = np.flatnonzero((truth[:-1, 4] >= 0) & (truth[1:, 4] < 0))
    k = np.where(truth[k, 2] >= truth[k + 1, 2], k, k + 1)
    apexes = truth[k]
    assert len(apexes) >= 10
    settled = apexes[8:]            # after 8 strides (the release apex is stride 1's)
    speed_err = np.abs(settled[:, 3] - 0.6).max()
    clearance_err = np.abs(settled[:, 2] - terrain.height(settled[:, 1]) - 0.32).max()
    assert speed_err <= 0.05, speed_err
    assert clearance_err <= 0.02, clearance_err


def test_lockstep_is_deterministic_and_equals_headless(lockstep_bags):
    first, second = (_commands(b) for b in lockstep_bags)
    headless = runner.run(_scenario(LOCKSTEP_DURATION_S)).commands
    assert len(first) >= 11
    assert first == second
    assert first == headless


def test_killed_controller_makes_simulator_hold_safe_command(tmp_path):
    sc = _scenario(8.0)
    files = launch.write_params(sc, tmp_path, "realtime", record=True)
    graph = launch.Graph(files, launch.graph_env(next(_DOMAINS), tmp_path))
    log = tmp_path / "graph.log"
    try:
        _start_graph(graph, log, record=True)
        time.sleep(1.5)                              # a few strides under control
        graph.processes["controller"].send_signal(signal.SIGKILL)
        graph.wait(GRAPH_TIMEOUT_S)
    finally:
        graph.stop()
    text = log.read_text()
    holds = re.findall(r"decision tick t=([\d.]+) s; holding the safe command "
                       r"\(gamma_td=0, tau_s=0\) from t=([\d.]+) s", text)
    assert holds, text
    t_decision, t_hold = map(float, holds[-1])
    # The contract's rule (driver.DriverLoop.expire): the first tick more than 50 ms of sim
    # time after the decision tick, i.e. 51 ticks at 1 kHz (in whole ticks: the logged
    # times are rounded to the ms).
    assert round((t_hold - t_decision) * sc.sensors.rate_hz) == 51
    # From the hold on, the driver's torque is the safe command's: flight servo to gamma=0,
    # none in stance. effort[k+1] is the torque chosen at tick k (held over [k, k+1]).
    rows, effort = _sensor_ticks(files.bag)
    kp, kd, limit = sc.driver.kp_Nm_per_rad, sc.driver.kd_Nms_per_rad, sc.robot.torque_limit_Nm
    contact = False
    checked = 0
    for k in range(len(rows) - 1):
        contact = next_in_contact(contact, rows[k, 1], sc.contact_thresholds.touchdown_N,
                                  sc.contact_thresholds.liftoff_N)
        if rows[k, 0] >= t_hold + 1e-3 and round((rows[k + 1, 0] - rows[k, 0]) * 1e3) == 1:
            want = 0.0 if contact else float(np.clip(-kp * rows[k, 3] - kd * rows[k, 5],
                                                      -limit, limit))
            assert effort[k + 1] == pytest.approx(want, abs=1e-9), rows[k, 0]
            checked += 1
    assert checked > 10


def _start_sim(tmp_path: Path, *ros_args: str) -> subprocess.CompletedProcess:
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    return subprocess.run(launch.node_command(launch.SIM_MODULE, *ros_args), env=env,
                          capture_output=True, text=True, timeout=SUBPROCESS_TIMEOUT_S)


@pytest.mark.parametrize("args, message", [
    (["-p", "robot.body_mass_kg:=-4.0"], "robot.body_mass_kg: must be in (0, 1000] kg"),
    (["-p", "terrain.soil:=quicksand"], "terrain.soil: unknown soil 'quicksand'"),
    (["-p", "scenario:=no-such-scenario"], "no such file or preset"),
    (["-p", "mode:=fast"], "parameter mode"),
    (["-p", "robot.body_mas_kg:=4.0"], "parameter robot.body_mas_kg: unknown"),
])
def test_bad_parameters_fail_at_start(tmp_path, args, message):
    result = _start_sim(tmp_path, *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], result.stderr


def test_bad_scenario_file_fails_at_start(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: bad\nrobot: {body_mass_kg: 4.0, wheels: 3}\n")
    result = _start_sim(tmp_path, "-p", f"scenario:={bad}")
    assert result.returncode == 2
    assert result.stderr.strip() == "monopod_sim: robot.wheels: unknown key; allowed: " \
        "body_mass_kg, foot_mass_kg, leg_rest_length_m, leg_stiffness_N_per_m, " \
        "leg_damping_Ns_per_m, torque_limit_Nm"


def test_contract_check_passes_on_our_simulator(tmp_path):
    # Lockstep: the sensor stream does not depend on how loaded the machine is.
    files = launch.write_params(_scenario(30.0), tmp_path, "lockstep", record=False)
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    graph = launch.Graph(files, env)
    try:
        _start_graph(graph, tmp_path / "graph.log", record=False)
        check = subprocess.run([sys.executable, "-m", "monopod_tools.cli", "contract", "check",
                                "--duration", "2"], env=env, capture_output=True, text=True,
                               timeout=SUBPROCESS_TIMEOUT_S)
    finally:
        graph.stop()
    assert check.returncode == 0, check.stdout + check.stderr
    assert "0 failed" in check.stdout


def test_contract_check_fails_without_a_driver(tmp_path):
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    check = subprocess.run([sys.executable, "-m", "monopod_tools.cli", "contract", "check",
                            "--duration", "0.5"], env=env, capture_output=True, text=True,
                           timeout=SUBPROCESS_TIMEOUT_S)
    assert check.returncode == 1
    assert "FAIL  /monopod/imu has a publisher: none" in check.stdout


def test_controller_publishes_the_soil_map_as_headless(lockstep_bags):
    """/monopod/soil_map: one PointCloud2 per footprint with the named fields of the
    contract, the footprints the headless run writes to soil_map.csv (float32)."""
    from monopod_msgs_py.point_cloud import from_cloud

    with BagReader(lockstep_bags[0]) as reader:
        clouds = [reader.decode(m) for m in reader.raw_messages([topics.SOIL_MAP.name])]
    assert clouds and all(c.width == 1 for c in clouds)
    assert [f.name for f in clouds[0].fields] == list(topics.SOIL_MAP_FIELDS)
    points = [from_cloud(c) for c in clouds]
    headless = runner.run(_scenario(LOCKSTEP_DURATION_S)).soil_map
    assert len(points) == len(headless)
    for p, row in zip(points, headless):
        assert p["x"][0] == pytest.approx(row["x"], abs=1e-5)
        assert p["z"][0] == pytest.approx(row["y"], abs=1e-5)
        assert p["k_g"][0] == pytest.approx(row["k_g"], rel=1e-6)
        assert p["sinkage_m"][0] == pytest.approx(row["sinkage_m"], abs=1e-7)
        assert p["soil_class"][0] == row["soil_class"]
