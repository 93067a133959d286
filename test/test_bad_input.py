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
import sys
import time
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


# -- hostile files: one loader for every file we read (monopod_msgs_py.yaml12) ---------------

def _bomb(key: str, levels: int = 9, width: int = 9) -> str:
    items = ["&a0 [lol]"] + [f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]"
                             for i in range(1, levels)]
    return f"{key}: [{', '.join(items)}]\n"


HOSTILE_SCENARIOS = [
    ("bomb-gravity", _bomb("gravity"), "aliases expand the document by 1.03e+08 nodes (at most "
                                       "100000 accepted)"),
    ("bomb-commands", _bomb("commands"), "aliases expand the document by"),
    ("deep-flow", "gravity: " + "[" * 100_000 + "]" * 100_000 + "\n",
     "line 2: collections nested deeper than 100 levels (at most 100 accepted)"),
    ("deep-block", "description:\n" + "  " + "- " * 100_000 + "x\n",
     "collections nested deeper than 100 levels"),
    ("deep-alias-chain", "description: [&l0 [1], " + ", ".join(
        f"&l{i} [*l{i - 1}]" for i in range(1, 150)) + "]\n", "deeper than 100 levels through "
                                                           "aliases"),
    ("recursive-alias", "description: &a [*a]\n", "recursive aliases are not accepted"),
    ("duplicate-key", "robot: {body_mass_kg: 4, body_mass_kg: 6}\n",
     "line 2: duplicate key 'body_mass_kg' (first at line 2; a key may appear once per "
     "mapping)"),
    ("duplicate-top", "seed: 1\nseed: 2\n", "line 3: duplicate key 'seed' (first at line 2"),
    ("bad-date", "description: 2001-13-45\n", "'2001-13-45' cannot be read as timestamp"),
    ("huge-int", "seed: " + "9" * 5000 + "\n", "cannot be read as int"),
    ("huge-float-int", "gravity: 1" + "0" * 400 + "\n", "gravity: expected a body name or a "
                                                         "number [m/s^2], got an integer too "
                                                         "large for a float"),
    ("huge-int-field", "robot: {body_mass_kg: 1" + "0" * 400 + "}\n",
     "robot.body_mass_kg: expected a number, got an integer too large for a float"),
    ("unsorted-commands", "commands: [{t_s: 10.0, speed_mps: 0.3}, {t_s: 1.0, speed_mps: 0.5}]\n",
     "commands[1].t_s: 1 s comes before commands[0].t_s 10 s; list the commands in time order"),
    ("command-after-end", "duration_s: 5.0\ncommands: [{t_s: 6.0, speed_mps: 0.3}]\n",
     "commands[0].t_s: must lie within the run [0, 5] s, got 6.0"),
    ("huge-string-value", "gravity: " + "x" * 1_000_000 + "\n", "gravity: unknown body 'xxx"),
    ("mixed-type-keys", "1: a\nb: 2\n", "1: unknown key"),
]


@pytest.mark.parametrize("case, text, key", HOSTILE_SCENARIOS,
                         ids=[c[0] for c in HOSTILE_SCENARIOS])
def test_hostile_scenario_is_one_line(tmp_path, capsys, case, text, key):
    path = tmp_path / "bad.yaml"
    path.write_text("name: bad\n" + text)
    out = tmp_path / "out"
    assert cli.main(["run", str(path), "--out", str(out)]) == 2
    line = _one_line(capsys)
    assert line.startswith("monopod run: ") and key in line and len(line) < 400, line[:400]
    assert not out.exists()


def test_merge_keys_may_override_and_capitals_name_a_body(tmp_path):
    path = tmp_path / "ok.yaml"
    path.write_text("robot: &r {body_mass_kg: 4.0}\ngravity: Mars\n")
    sc = scenario_mod.load(path)
    assert sc.gravity_mps2 == 3.711 and sc.robot.body_mass_kg == 4.0
    from monopod_msgs_py import yaml12
    assert yaml12.load("a: &a {x: 1, y: 2}\nb: {<<: *a, x: 3}\n")["b"] == {"x": 3, "y": 2}


def test_file_size_is_checked_before_reading(tmp_path, capsys):
    from monopod_msgs_py import yaml12
    big = tmp_path / "big.yaml"
    with big.open("wb") as f:               # sparse: 1 GB on paper, nothing on disk
        f.truncate(10 ** 9)
    assert cli.main(["run", str(big), "--out", str(tmp_path / "out")]) == 2
    assert _one_line(capsys) == (f"monopod run: scenario {big}: invalid YAML (YAML file is 1000 "
                                 f"MB; at most {yaml12.MAX_FILE_BYTES / 1e6:.4g} MB accepted)")


CSV_CASES = [
    ("text-in-x", "x,y\n0,0\nabc,1\n2,0\n", "row 3, column 1: expected a number, got 'abc'"),
    ("x-nan", "x,y\n0,0\nnan,1\n2,0\n", "row 3, column x: must be a finite number, got nan"),
    ("x-inf", "x,y\n0,0\n1,0\ninf,1\n", "row 4, column x: must be a finite number, got inf"),
    ("y-nan", "x,y\n0,0\n1,nan\n", "row 3, column y: must be a finite number, got nan"),
    ("span-1e9", "x,y\n0,0\n1e9,0\n", "1e+09 m in cells of 0.01 m is 1e+11 cells; at most 2e+06 "
                                      "accepted"),
    ("not-increasing", "x,y\n0,0\n1,0\n1,1\n", "row 4: x must increase strictly, got 1.0 after "
                                               "1.0"),
    ("one-row", "x,y\n0,0\n", "needs at least 2 rows of x,y, got 1"),
    ("short-row", "x,y\n0,0\n1\n", "row 3 has 1 values, the header 2"),
    ("unknown-column", "x,y,colour\n0,0,1\n1,0,1\n", "row 1: unknown column 'colour'; needs a "
                                                     "header with columns x and y"),
    ("repeated-column", "x,y,x\n0,0,0\n1,0,1\n", "row 1: a column repeated"),
    ("soil-range", "x,y,k_g\n0,0,1e5\n1,0,-1\n", "row 3, column k_g: must be in (0, 1e+10]"),
    ("mu-order", "x,y,mu_s,mu_c\n0,0,0.5,0.6\n1,0,0.5,0.4\n", "row 2: mu_c must be <= mu_s"),
    ("binary", bytes(range(256)), "not a text file"),
]


@pytest.mark.parametrize("case, text, key", CSV_CASES, ids=[c[0] for c in CSV_CASES])
def test_bad_csv_terrain_is_one_line(tmp_path, capsys, case, text, key):
    csv = tmp_path / "t.csv"
    csv.write_bytes(text if isinstance(text, bytes) else text.encode())
    path = tmp_path / "s.yaml"
    path.write_text(f"duration_s: 0.1\nterrain: {{kind: csv, path: {csv}}}\n")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    line = _one_line(capsys)
    assert line.startswith(f"monopod run: terrain: terrain csv {csv}") and key in line, line
    assert not (tmp_path / "out").exists()


def test_good_csv_terrain_runs(tmp_path):
    csv = tmp_path / "t.csv"
    csv.write_text("x,y,k_g\n# a comment\n-2,0,4e5\n10,0.1,4e5\n")
    path = tmp_path / "s.yaml"
    path.write_text(f"duration_s: 0.2\nterrain: {{kind: csv, path: {csv}}}\n")
    assert cli.main(["run", str(path), "--out", str(tmp_path / "out")]) == 0


SWEEP_CASES = [
    ("one-axis-1e9", "grid: {gravity: {start: 1.0, stop: 2.0, num: 1000000000}}",
     "grid: 1e+09 runs; at most 100000 accepted in one sweep (split it into several specs)"),
    ("three-axes-1000", "grid: {gravity: {start: 1, stop: 2, num: 1000}, seed: {start: 0, "
                        "stop: 9, num: 1000}, duration_s: {start: 0.1, stop: 1, num: 1000}}",
     "grid: 1e+09 runs; at most 100000 accepted"),
    ("range-nan", "grid: {gravity: {start: .nan, stop: 2.0, num: 3}}",
     "grid.gravity.start: expected a finite number, got nan"),
    ("bomb", _bomb("grid"), "aliases expand the document by"),
]


@pytest.mark.parametrize("case, text, key", SWEEP_CASES, ids=[c[0] for c in SWEEP_CASES])
def test_bad_sweep_spec_is_one_line(tmp_path, capsys, case, text, key):
    spec = tmp_path / "spec.yaml"
    spec.write_text(f"base: flat-stiff\nset: {{duration_s: 0.1}}\n{text}\n")
    assert cli.main(["sweep", str(spec), "--workers", "1", "--out", str(tmp_path / "t.csv")]) == 2
    line = _one_line(capsys)
    assert line.startswith("monopod sweep: ") and key in line, line
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("address, code, key", [
    ("not-an-address", 2, "--scheduler 'not-an-address': expected a Dask scheduler address "
                          "tcp://HOST:PORT"),
    ("tcp://127.0.0.1:99999", 2, "(PORT 1-65535)"),
    ("tcp://127.0.0.1:1", 69, "--scheduler tcp://127.0.0.1:1: no Dask scheduler answered within "
                              "3 s"),
])
def test_bad_scheduler_is_one_line(tmp_path, capsys, address, code, key):
    spec = tmp_path / "spec.yaml"
    spec.write_text("base: flat-stiff\nset: {duration_s: 0.1}\ngrid: {gravity: [1.0]}\n")
    start = time.monotonic()
    assert cli.main(["sweep", str(spec), "--scheduler", address, "--no-progress",
                     "--out", str(tmp_path / "t.csv")]) == code
    took = time.monotonic() - start
    line = _one_line(capsys)
    assert key in line, line
    assert took < 3.0 + 30.0, took      # the connect timeout, and a hang guard for the rest
    assert not (tmp_path / "t.csv").exists()


@pytest.mark.parametrize("argv, key", [
    (["play", "bag", "--rate", "abc"],
     "monopod play: error: argument --rate: invalid float value: 'abc' (see monopod play --help)"),
    (["run"], "monopod run: error: the following arguments are required: scenario"),
    (["nonsense"], "monopod: error: argument COMMAND: invalid choice: 'nonsense'"),
    (["sweep", "s.yaml", "--workers", "two"], "argument --workers: invalid int value: 'two'"),
])
def test_argparse_error_is_one_line(capsys, argv, key):
    with pytest.raises(SystemExit) as exit_:
        cli.main(argv)
    assert exit_.value.code == 2
    assert key in _one_line(capsys)


def test_every_subcommand_has_help(capsys):
    parser = cli.build_parser()
    names = [a for a in parser._subparsers._group_actions[0].choices]
    assert {"run", "simulate", "sweep", "launch", "play", "record", "bag"} <= set(names)
    for argv in [["--help"], *([n, "--help"] for n in names), ["bag", "info", "--help"]]:
        with pytest.raises(SystemExit) as exit_:
            cli.main(argv)
        assert exit_.value.code == 0, argv
        assert capsys.readouterr().out.startswith("usage: "), argv


NODE_EXECUTABLES = {"monopod_sim": "monopod_sim.node", "monopod_control": "monopod_control.node",
                    "monopod_driver": "monopod_hardware.driver_node",
                    "monopod_viz": "monopod_viz.node", "monopod_foxglove": "monopod_viz.bridge_node",
                    "monopod_record": "monopod_bag.record_node",
                    "monopod_play": "monopod_bag.play_node"}


@pytest.mark.parametrize("name", list(NODE_EXECUTABLES))
def test_node_help_starts_nothing(tmp_path, name):
    """``NODE --help`` (the console script's ``main()``): help, exit 0, no rclpy.init (which
    would write a log file into ROS_LOG_DIR)."""
    env = launch.graph_env(next(_DOMAINS), tmp_path)       # writes its FastDDS profile here
    logs = tmp_path / "ros-log"
    logs.mkdir()
    env["ROS_LOG_DIR"] = str(logs)
    result = subprocess.run(
        [sys.executable, "-c", f"import sys; from {NODE_EXECUTABLES[name]} import main; "
                               "sys.exit(main())", "--help"],
        env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith(f"usage: {name} --ros-args"), result.stdout
    assert result.stderr == "" and not list(logs.iterdir())


def test_params_file_that_is_a_list(tmp_path):
    params = tmp_path / "list.yaml"
    params.write_text("- a\n- b\n")
    result = _node(tmp_path, launch.SIM_MODULE, "--params-file", str(params))
    assert result.returncode == 2, result.stderr
    assert result.stderr.strip().splitlines() == [
        f"monopod_sim: --params-file {params}: expected a mapping NODE: {{ros__parameters: "
        "{NAME: VALUE}} at the top level, got a list"], result.stderr
