"""``monopod launch`` and ``launch/monopod.launch.py`` are made from one graph description
(``monopod_bringup.graph_nodes``): the same nodes, each with the same params-file section and
the same wiring. The launch file runs here against stand-ins of ``launch`` / ``launch_ros``
(not on PyPI) that record the nodes it declares."""
from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import pytest
import yaml

from monopod_bringup import graph_nodes, launch, params_files
from monopod_sim import scenario as scenario_mod
from monopod_viz.foxglove_live import DEFAULT_PORT

ROOT = Path(__file__).resolve().parents[1]
# What only monopod launch knows and passes: its copy of the scenario, its status file, the
# run's tick rate for the recorder.
# What only `monopod launch` knows: the run (scenario, tick rate), its plumbing (status and
# report files) and the SCHED_FIFO priorities of its --mode realtime / --hardware mock runs
# (the launch file runs every node at normal scheduling).
LAUNCH_ONLY = {"scenario", "status_file", "sensor_rate_hz", "report_file", "realtime_priority"}


class _Recorder:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


def _launch_file_nodes(arguments: dict[str, str]) -> list[dict]:
    """The nodes ``launch/monopod.launch.py`` declares for ``arguments`` (name -> value)."""
    fake = {name: types.ModuleType(name) for name in (
        "launch", "launch.actions", "launch.event_handlers", "launch.events",
        "launch.substitutions", "launch_ros", "launch_ros.actions", "ament_index_python",
        "ament_index_python.packages")}
    fake["launch"].LaunchDescription = lambda actions: actions
    for name in ("DeclareLaunchArgument", "EmitEvent", "OpaqueFunction", "RegisterEventHandler"):
        setattr(fake["launch.actions"], name, type(name, (_Recorder,), {}))
    fake["launch.event_handlers"].OnProcessExit = type("OnProcessExit", (_Recorder,), {})
    fake["launch.events"].Shutdown = type("Shutdown", (_Recorder,), {})
    fake["launch_ros.actions"].Node = type("Node", (_Recorder,), {})
    fake["ament_index_python.packages"].get_package_share_directory = \
        lambda package: str(ROOT / "monopod_bringup")   # share/monopod/config = config/

    class Configuration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]
    fake["launch.substitutions"].LaunchConfiguration = Configuration
    saved = {name: sys.modules.get(name) for name in fake}
    sys.modules.update(fake)
    try:
        spec = importlib.util.spec_from_file_location("monopod_launch_file",
                                                      ROOT / "launch" / "monopod.launch.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        actions = module.generate_launch_description()
    finally:
        for name, old in saved.items():
            if old is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = old
    defaults = {a.args[0]: a.kwargs["default_value"] for a in actions
                if type(a).__name__ == "DeclareLaunchArgument"}
    context = {**defaults, **arguments}
    opaque = next(a for a in actions if type(a).__name__ == "OpaqueFunction")
    return [a.kwargs for a in opaque.kwargs["function"](context)
            if type(a).__name__ == "Node"]


def _console_scripts() -> dict[str, str]:
    """Executable -> module, from setup.py's entry points."""
    text = (ROOT / "setup.py").read_text()
    entries = text[text.index('"console_scripts": [') + 20:].split("]")[0]
    pairs = [e.strip().strip('",') for e in entries.split("\n") if "=" in e]
    return {k.strip(): v.strip().split(":")[0] for k, v in (p.split("=") for p in pairs)}


def _effective(parameters: list) -> dict:
    """A launch_ros ``parameters`` list (params files, then dicts) as the node's values."""
    out: dict = {}
    for item in parameters:
        if isinstance(item, dict):
            out.update(item)
    return out


def _command_parameters(cmd: list[str], node: str) -> dict:
    """The parameters a ``monopod launch`` command line gives node ``node``."""
    out: dict = {}
    for flag, value in zip(cmd, cmd[1:]):
        if flag == "--params-file":
            out.update(yaml.safe_load(Path(value).read_text())[node]["ros__parameters"])
        elif flag == "-p":
            name, _, text = value.partition(":=")
            out[name] = yaml.safe_load(text)
    return out


@pytest.mark.parametrize("hardware", graph_nodes.HARDWARE_CHOICES)
@pytest.mark.parametrize("record", [True, False], ids=["record", "no-record"])
@pytest.mark.parametrize("foxglove", [False, True], ids=["", "foxglove"])
def test_both_launchers_start_the_same_graph(tmp_path, hardware, record, foxglove):
    body = graph_nodes.DEFAULT_BODY
    bag = str(tmp_path / "out" / "bag")
    declared = _launch_file_nodes({"hardware": hardware, "record": str(record).lower(),
                                   "bag": bag, "foxglove": str(foxglove).lower()})
    sc = scenario_mod.load(params_files.BODIES[body])
    files = launch.write_params(sc, tmp_path / "out", record=record, foxglove=foxglove)
    graph = launch.Graph(files, {}, hardware=hardware, sensor_rate_hz=sc.sensors.rate_hz)
    commands = graph.commands(record, foxglove_port=8765 if foxglove else None)
    scripts = _console_scripts()
    # the same nodes, in the same order, each run by the same code
    assert [(scripts[n["executable"]], n["name"]) for n in declared] == \
        [(cmd[cmd.index("--ros-args") - 1], graph.names[role]) for role, cmd in commands.items()]
    config = yaml.safe_load((params_files.CONFIG_DIR / f"{body}.yaml").read_text())
    for node, (role, cmd) in zip(declared, commands.items()):
        name = node["name"]
        # the launch file: the checked-in config's section (if the node reads one), then its
        # wiring; monopod launch: its params file and command line
        reads_file = any(isinstance(p, str) for p in node["parameters"])
        theirs = {**(config[name]["ros__parameters"] if reads_file else {}),
                  **_effective(node["parameters"])}
        mine = _command_parameters(cmd, name)
        if "scenario" in mine:
            assert scenario_mod.load(mine["scenario"]) == scenario_mod.load(theirs["scenario"])
        if foxglove and role == "foxglove":
            assert mine.pop("port") == 8765 == DEFAULT_PORT   # the launch file: the default
        if role == "recorder":
            # the viz node it hosts: the same section, from launch's file or the config's
            assert mine.keys() >= {"viz_params_file"}, mine
            sections = [yaml.safe_load(Path(d.pop("viz_params_file")).read_text())[
                graph_nodes.VIZ_NODE]["ros__parameters"] for d in (mine, theirs)]
            assert sections[0] == sections[1]
        assert {k: v for k, v in mine.items() if k not in LAUNCH_ONLY} == \
            {k: v for k, v in theirs.items() if k not in LAUNCH_ONLY}, role
    # the viz node runs in the recorder's process when there is one
    assert ("viz" in commands) == (not record)
    # the robot's side waits for every sensor subscriber of the graph: the controller, the
    # recorder (and its viz node) or the viz node alone, the bridge
    robot = _command_parameters(commands["simulator"], graph.names["simulator"])
    assert robot["wait_for_subscribers"] == 2 + foxglove
