"""Self-contained configuration: the checked-in params files per body, a controller node that
refuses to run without its robot, refuses unknown parameters and logs what it runs, and one
robot-and-contact section that every node (simulator, controller, driver, viz) runs with."""
from __future__ import annotations

import dataclasses
import itertools
import os
import signal
import subprocess
import time

import pytest
import yaml

from monopod_bringup import graph_nodes, launch, params_files
from monopod_control.estimator import EstimatorConfig
from monopod_control.params import from_parameters
from monopod_msgs_py import robot_section
from monopod_sim import scenario as scenario_mod
from monopod_tools import cli
from processes import stop

_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 15, _BASE + 20))


def test_checked_in_files_are_the_generators(tmp_path):
    assert params_files.stale_body_files() == []
    assert cli.main(["config", "write", "--out", str(tmp_path)]) == 0
    for body in params_files.BODIES:
        assert (tmp_path / f"{body}.yaml").read_text() == \
            (params_files.CONFIG_DIR / f"{body}.yaml").read_text()
    (tmp_path / "moon.yaml").write_text("monopod_sim: {}\n")
    assert params_files.stale_body_files(tmp_path) == ["moon"]
    assert cli.main(["config", "check", str(tmp_path)]) == 1


@pytest.mark.parametrize("body", sorted(params_files.BODIES))
def test_body_file_equals_what_monopod_launch_writes(tmp_path, body):
    preset = params_files.BODIES[body]
    sc = scenario_mod.load(preset)
    checked_in = yaml.safe_load((params_files.CONFIG_DIR / f"{body}.yaml").read_text())
    files = launch.write_params(sc, tmp_path, "lockstep", record=False)
    assert set(checked_in) == set(graph_nodes.SECTIONS)
    wiring = {spec.name: spec.parameters for hardware in graph_nodes.HARDWARE_CHOICES
              for spec in graph_nodes.graph_nodes(hardware, record=False)}
    for node in graph_nodes.SECTIONS:
        written = yaml.safe_load(files.params_file(node).read_text())[node]["ros__parameters"]
        mine = checked_in[node]["ros__parameters"]
        if node == launch.SIM_NODE:
            # launch names its copy of the scenario, the file names the preset
            assert scenario_mod.load(written.pop("scenario")) == sc
            assert mine.pop("scenario") == preset
        # launch adds the graph's wiring, which the launch file passes after the file
        assert {k: v for k, v in written.items() if k not in wiring.get(node, {})} == mine, node
        assert {k: written[k] for k in wiring.get(node, {})} == wiring.get(node, {}), node
    control = from_parameters(checked_in[launch.CONTROL_NODE]["ros__parameters"])
    assert control.gravity_mps2 == sc.gravity_mps2 and control.robot == sc.robot
    assert control.contact_thresholds == sc.contact_thresholds
    # One robot-and-contact section, the same keys and values in every node's section.
    section = robot_section.to_parameters(sc.robot_section)
    for node in (launch.CONTROL_NODE, launch.DRIVER_NODE, launch.VIZ_NODE):
        mine = checked_in[node]["ros__parameters"]
        assert {k: mine[k] for k in section} == section, node
        assert not any(k.startswith("thresholds.") for k in mine), node   # derived


def _controller(tmp_path, *ros_args: str, run_s: float | None = None):
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    cmd = launch.node_command(launch.CONTROL_MODULE, *ros_args)
    if run_s is None:
        return subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    deadline = time.monotonic() + run_s
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    return proc.returncode, out


@pytest.mark.parametrize("args, message", [
    ([], "monopod_control: parameter gravity_mps2: required"),
    (["--params-file", str(params_files.CONFIG_DIR / "mars.yaml"), "-p",
      "monopod_control:robot.body_mas_kg:=4.0"],
     "monopod_control: parameter robot.body_mas_kg: unknown for monopod_control"),
    (["--params-file", str(params_files.CONFIG_DIR / "mars.yaml"), "-p",
      "monopod_control:initial.t:=1765432100.0"], "monopod_control: parameter initial.t: must be 0"),
])
def test_controller_refuses_bad_configuration_on_one_line(tmp_path, args, message):
    result = _controller(tmp_path, *args)
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message), result.stderr


def test_controller_logs_its_configuration(tmp_path):
    code, out = _controller(tmp_path, "--params-file",
                            str(params_files.CONFIG_DIR / "moon.yaml"), run_s=15.0)
    assert code == 0, out
    line = next(l for l in out.splitlines() if "configuration " in l)
    sc = scenario_mod.load(params_files.BODIES["moon"])
    th = sc.contact_thresholds
    for part in (f"g={sc.gravity_mps2:g} m/s^2", f"robot M={sc.robot.body_mass_kg:g} kg",
                 f"contact {th.touchdown_N:.4g}/{th.liftoff_N:.4g} N"):
        assert part in line, (part, line)


# -- one robot-and-contact section: what every node logs it runs with -------------------------

SECTION_NODES = {launch.SIM_NODE: launch.SIM_MODULE, launch.CONTROL_NODE: launch.CONTROL_MODULE,
                 launch.DRIVER_NODE: launch.DRIVER_MODULE, launch.VIZ_NODE: launch.VIZ_MODULE}


def _logged_sections(tmp_path, params: dict[str, str]) -> dict[str, dict]:
    """Start each node of ``params`` (node -> params file) at once; the robot section each
    logs at start (the nodes are stopped once they have logged it)."""
    procs = {}
    for node, path in params.items():
        log = tmp_path / f"{node}.log"
        env = launch.graph_env(next(_DOMAINS), tmp_path / node)
        procs[node] = (subprocess.Popen(launch.node_command(SECTION_NODES[node], "--params-file",
                                                            str(path)),
                                        env=env, stdout=log.open("w"), stderr=subprocess.STDOUT),
                       log)
    logged: dict[str, dict] = {}
    deadline = time.monotonic() + 120.0
    try:
        while len(logged) < len(procs) and time.monotonic() < deadline:
            for node, (proc, log) in procs.items():
                record = next((r for r in map(robot_section.parse_log_line,
                                              log.read_text().splitlines()) if r), None)
                if record is not None:
                    logged[node] = record
                else:
                    assert proc.poll() is None, (node, log.read_text())
            time.sleep(0.2)
    finally:
        for proc, _ in procs.values():
            stop(proc, 30.0)
    assert set(logged) == set(procs), {n: log.read_text() for n, (_, log) in procs.items()}
    return logged


@pytest.mark.parametrize("body", sorted(params_files.BODIES))
def test_every_node_runs_the_robot_section_of_its_config(tmp_path, body):
    config = params_files.CONFIG_DIR / f"{body}.yaml"
    logged = _logged_sections(tmp_path, {node: str(config) for node in SECTION_NODES})
    expected = params_files.scenario_mod.load(params_files.BODIES[body]).robot_section
    for node, record in logged.items():
        assert record == expected.log_record(), node
        assert record["contact.origin"] == "derived", node


def test_explicit_thresholds_and_sensor_model_reach_every_node(tmp_path):
    text = (scenario_mod.preset_text("crater-moon")
            + "thresholds: {touchdown_N: 3.5, liftoff_N: 1.5}\n"
            + "sensors: {force_std_N: 0.5, accel_std_mps2: 0.08}\n")
    (tmp_path / "moon.yaml").write_text(text)
    sc = scenario_mod.load(tmp_path / "moon.yaml")
    files = launch.write_params(sc, tmp_path / "out", record=False)
    logged = _logged_sections(tmp_path, {node: str(files.params_file(node))
                                         for node in SECTION_NODES})
    for node, record in logged.items():
        assert record == sc.robot_section.log_record(), node
        assert (record["contact.touchdown_N"], record["contact.liftoff_N"],
                record["contact.origin"]) == (3.5, 1.5, "explicit"), node
        assert record["sensors.force_std_N"] == 0.5, node


def test_the_estimator_weighs_with_the_scenario_sensor_model(tmp_path):
    from monopod_bringup.setups import controller_setup
    base = scenario_mod.load("crater-moon")
    noisy = base.replace(sensors=dataclasses.replace(base.sensors, force_std_N=0.5,
                                                     leg_angle_rate_std=0.02))
    estimator = controller_setup(noisy).controller.estimator
    assert (estimator.force_std_N, estimator.leg_angle_rate_std_radps) == (0.5, 0.02)
    # the derived contact rule follows the noise floor: 6 sigma of the force noise
    assert controller_setup(noisy).contact_thresholds.touchdown_N == pytest.approx(3.0)
    # the default sensor model gives the estimator its defaults (default runs unchanged)
    assert controller_setup(base).controller.estimator == EstimatorConfig()
    (tmp_path / "bad.yaml").write_text("controller: {kind: xmp, estimator: {force_std_N: 0.3}}\n")
    with pytest.raises(scenario_mod.ScenarioError,
                       match="controller.estimator.force_std_N: .*set sensors.force_std_N"):
        controller_setup(scenario_mod.load(tmp_path / "bad.yaml"))
