"""Every bad input is refused up front: exit 2, one line on stderr naming the key or file,
no traceback, nothing written.

One table of bad scenarios runs through ``monopod run``, ``monopod simulate`` and ``monopod
launch`` (in process: a traceback would fail the test as an exception); a second table of
bad node parameters starts the real ``monopod_sim`` and ``monopod_control`` processes.
"""
from __future__ import annotations

import itertools
import os
import subprocess
from pathlib import Path

import pytest

from monopod_bringup import launch
from monopod_control.params import to_parameters
from monopod_bringup.setups import controller_setup
from monopod_sim import scenario as scenario_mod
from monopod_tools import cli

_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 20, _BASE + 25))

# (id, scenario YAML text or bytes, what the one line must name)
BAD_SCENARIOS = [
    ("binary", bytes(range(256)) * 4, "invalid YAML"),
    ("seed", "seed: -1\n", "seed: must be in [0, "),
    ("terrain-seed", "terrain: {kind: rough, seed: -3}\n", "terrain.seed: must be in [0, "),
    ("below-leg", "initial: {height_m: 0.1}\n", "initial.height_m:"),
    ("duration-inf", "duration_s: .inf\n", "duration_s: must be in (0, 3600] s, got inf"),
    ("duration-huge", "duration_s: 1.0e9\n", "duration_s: must be in (0, 3600] s"),
    ("gravity-huge", "gravity: 1.0e6\n", "gravity: must be in (0, 30] m/s^2, got 1000000.0"),
    ("gravity-inf", "gravity: .inf\n", "gravity: must be in (0, 30] m/s^2, got inf"),
    ("gravity-nan", "gravity: .nan\n", "gravity: must be in (0, 30] m/s^2, got nan"),
    ("gravity-body", "gravity: jupiter\n", "gravity: unknown body 'jupiter'"),
    ("speed", "controller: {kind: xmp, speed_mps: 50.0}\n", "controller: speed 50 m/s exceeds"),
    ("noise-nan", "sensors: {force_std_N: .nan}\n", "sensors.force_std_N: must be in [0, 100] N"),
    ("rate", "sensors: {rate_hz: 0.0}\n", "sensors.rate_hz: must be in [10, 100000] Hz"),
    ("max-stance", "integrator: {max_stance_s: -1.0}\n",
     "integrator.max_stance_s: must be > 0 s, got -1.0"),
    ("release-speed", "initial: {speed_mps: 50.0}\n", "initial.speed_mps: must be in [-10, 10]"),
    ("mass", "robot: {body_mass_kg: -4.0}\n", "robot.body_mass_kg: must be in (0, 1000] kg"),
    ("soil", "terrain: {soil: {k_g: .nan, mu_s: 0.5, mu_c: 0.4}}\n", "terrain.soil.k_g: must be"),
    ("terrain-length", "terrain: {length_m: 1.0e9}\n", "terrain.length_m: must be in (0, 10000]"),
    ("command-speed", "commands: [{t_s: 1.0, speed_mps: 50.0}]\n",
     "commands[0].speed_mps: must be in [-10, 10] m/s"),
    ("unknown-key", "robot: {wheels: 3}\n", "robot.wheels: unknown key"),
]
COMMANDS = {"run": [], "simulate": ["--open-loop", "0.08,-1.4"], "launch": []}
# Open loop (`simulate --open-loop`) has no controller, so its targets are not checked.
CLOSED_LOOP_ONLY = {"speed"}


def _one_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err + captured.out
    return lines[0]


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("case, text, key", BAD_SCENARIOS, ids=[c[0] for c in BAD_SCENARIOS])
def test_bad_scenario_is_refused_before_the_run(tmp_path, capsys, command, case, text, key):
    if command == "simulate" and case in CLOSED_LOOP_ONLY:
        pytest.skip("open loop: no controller targets")
    path = tmp_path / "bad.yaml"
    if isinstance(text, bytes):
        path.write_bytes(text)
    else:
        path.write_text("name: bad\n" + text)
    out = tmp_path / "out"
    assert cli.main([command, str(path), "--out", str(out), *COMMANDS[command]]) == 2
    line = _one_line(capsys)
    assert line.startswith(f"monopod {command}: ") and key in line, line
    assert not out.exists()


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("args, key", [
    (["--duration", "inf"], "duration_s: must be in (0, 3600] s, got inf"),
    (["--duration", "-1"], "duration_s: must be in (0, 3600] s, got -1.0"),
    (["--duration", "nan"], "duration_s: must be in (0, 3600] s, got nan"),
    (["--out", "{file}"], "is a file, not a directory"),
    (["--out", "{file}/sub"], "is a file, not a directory"),
    (["--out", "/proc/monopod-out"], "/proc/monopod-out: not writable"),
    (["--scenario-missing"], "no such file or preset"),
], ids=["duration-inf", "duration-negative", "duration-nan", "out-file", "out-under-file",
        "out-read-only", "missing-file"])
def test_bad_option_is_refused_before_the_run(tmp_path, capsys, command, args, key):
    afile = tmp_path / "a-file"
    afile.write_text("x")
    scenario = "flat-stiff"
    if args == ["--scenario-missing"]:
        scenario, args = str(tmp_path / "missing.yaml"), []
    args = [a.replace("{file}", str(afile)) for a in args]
    if "--out" not in args:
        args += ["--out", str(tmp_path / "out")]
    assert cli.main([command, scenario, *args, *COMMANDS[command]]) == 2
    line = _one_line(capsys)
    assert key in line, line
    assert not (tmp_path / "out").exists()
    assert afile.read_text() == "x"


# -- node parameters -------------------------------------------------------------------------

def _node(tmp_path: Path, module: str, *ros_args: str) -> subprocess.CompletedProcess:
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    return subprocess.run(launch.node_command(module, *ros_args), env=env, capture_output=True,
                          text=True, timeout=120)


def _control_params(tmp_path: Path) -> Path:
    sc = scenario_mod.load("fig4-mars-rough")
    import yaml
    path = tmp_path / "control.yaml"
    path.write_text(yaml.safe_dump({launch.CONTROL_NODE: {
        "ros__parameters": to_parameters(controller_setup(sc))}}))
    return path


def _refused_on_one_line(result: subprocess.CompletedProcess, key: str) -> None:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in result.stderr, \
        result.stderr


SIM_PARAMS = [
    ("seed:=-1", "seed: must be in [0, "),
    ("gravity:=1.0e6", "gravity: must be in (0, 30] m/s^2"),
    ("duration_s:=.inf", "duration_s: must be in (0, 3600] s, got inf"),
    ("initial.height_m:=0.1", "initial.height_m:"),
    ("sensors.force_std_N:=.nan", "sensors.force_std_N: must be in [0, 100] N, got nan"),
    ("integrator.max_stance_s:=-1.0", "integrator.max_stance_s: must be > 0 s"),
    ("lockstep_timeout_s:=-1.0", "parameter lockstep_timeout_s"),
    ("lockstep_timeout_s:=banana", "parameter lockstep_timeout_s: expected a number, got 'banana'"),
]
CONTROL_PARAMS = [
    ("gravity_mps2:=1.0e6", "gravity_mps2: must be in (0, 30] m/s^2"),
    ("robot.body_mass_kg:=-1.0", "robot.body_mass_kg: must be in (0, 1000] kg"),
    ("controller.xmp.speed_target_mps:=50.0", "speed 50 m/s exceeds"),
    ("sensors.rate_hz:=.nan", "sensors.rate_hz: must be in [10, 100000] Hz, got nan"),
    # rcl drops a -p whose type differs from the params file's: these ran on the file's g
    ("gravity_mps2:=banana", "parameter gravity_mps2: expected a number, got 'banana'"),
    ("gravity_mps2:=moon", "parameter gravity_mps2: expected a number, got 'moon'"),
    ("robot.body_mass_kg:='four'", "parameter robot.body_mass_kg: expected a number, got 'four'"),
    ("controller.xmp.com_refinement:=1", "controller.xmp.com_refinement: expected a boolean"),
    ("controller.algorithm:=mpc", "controller.algorithm: must be one of xmp, raibert, got 'mpc'"),
    ("controller.estimator.sink_exponent:=0.0", "controller.estimator.sink_exponent: must be in "
                                                "(0, 10], got 0.0"),
    ("time_base.max_gap_s:=-1.0", "time_base.max_gap_s: must be in (0, 3600] s, got -1.0"),
    ("estimate_rate_hz:=fast", "parameter estimate_rate_hz: expected a number, got 'fast'"),
]


@pytest.mark.parametrize("param, key", SIM_PARAMS, ids=[p for p, _ in SIM_PARAMS])
def test_bad_simulator_parameter(tmp_path, param, key):
    result = _node(tmp_path, launch.SIM_MODULE, "-p", param)
    _refused_on_one_line(result, key)


@pytest.mark.parametrize("param, key", CONTROL_PARAMS, ids=[p for p, _ in CONTROL_PARAMS])
def test_bad_controller_parameter(tmp_path, param, key):
    params = _control_params(tmp_path)
    result = _node(tmp_path, launch.CONTROL_MODULE, "--params-file", str(params), "-p",
                   f"{launch.CONTROL_NODE}:{param}")
    _refused_on_one_line(result, key)


DRIVER_PARAMS = [
    ("gravity_mps2:=banana", "parameter gravity_mps2: expected a number, got 'banana'"),
    ("robot.body_mass_kg:='four'", "parameter robot.body_mass_kg: expected a number, got 'four'"),
    ("sensors.force_std_N:=-1.0", "parameter sensors.force_std_N: must be in [0, 100] N"),
    ("thresholds.touchdown_N:=2.0", "thresholds: contact thresholds need 0 < liftoff_N <= "
                                    "touchdown_N"),
]


@pytest.mark.parametrize("param, key", DRIVER_PARAMS, ids=[p for p, _ in DRIVER_PARAMS])
def test_bad_driver_parameter(tmp_path, param, key):
    mars = Path(launch.__file__).parent / "config" / "mars.yaml"
    result = _node(tmp_path, launch.DRIVER_MODULE, "--params-file", str(mars), "-p",
                   f"{launch.DRIVER_NODE}:{param}")
    _refused_on_one_line(result, key)


@pytest.mark.parametrize("module, node", [(launch.CONTROL_MODULE, launch.CONTROL_NODE),
                                          (launch.DRIVER_MODULE, launch.DRIVER_NODE),
                                          (launch.VIZ_MODULE, launch.VIZ_NODE)])
def test_misspelt_key_in_a_params_file_is_named_as_unknown(tmp_path, module, node):
    mars = (Path(launch.__file__).parent / "config" / "mars.yaml").read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text(mars.replace("    robot.body_mass_kg:", "    robot.body_mas_kg:"))
    result = _node(tmp_path, module, "--params-file", str(bad))
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"{node}: parameter robot.body_mas_kg: unknown for {node}"
        + (" (see share/monopod/config/mars.yaml for every parameter)"
           if node == launch.CONTROL_NODE else "")], result.stderr


@pytest.mark.parametrize("module", [launch.SIM_MODULE, launch.CONTROL_MODULE])
def test_missing_params_file(tmp_path, module):
    missing = tmp_path / "nope.yaml"
    result = _node(tmp_path, module, "--params-file", str(missing))
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"{module.split('.')[0]}: --params-file {missing}: no such file"], result.stderr
