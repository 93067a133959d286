"""The node graph under faults and load: nothing lost, nothing silent.

* a 10 s lockstep recording with a busy process per core loses no tick;
* ``monopod launch`` names a node killed (SIGKILL) or stopped (SIGSTOP) on one line, stops the
  others and exits 3; Ctrl-C exits 130 with a closed bag of whole ticks;
* a lockstep simulator whose controller dies costs one timeout, then ends the run (exit 3);
* every node stops cleanly (exit 0, no traceback) on SIGTERM or SIGINT during start-up.

Each test runs its graph in its own ROS_DOMAIN_ID, from ``MONOPOD_GRAPH_DOMAIN_BASE`` + 30..49.
"""
from __future__ import annotations

import importlib
import itertools
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from monopod_bag import BagReader
from monopod_bag.completeness import sensor_gaps
from monopod_bringup import launch, supervisor
from monopod_bringup.setups import controller_setup
from monopod_control.params import to_parameters
from monopod_msgs_py import stop_signals, topics
from monopod_sim import scenario as scenario_mod
from processes import SIMULATOR_RUNNING, wait_for_log

SCENARIO = "fig4-mars-rough"
STOP_WAIT_S = 120.0    # a hang guard; a graph stopping on a loaded machine takes seconds
_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 30, _BASE + 50))
STRESS_S = 30.0      # a busy process never outlives this, even if the test is killed
BUSY = f"import time\nend = time.monotonic() + {STRESS_S}\nwhile time.monotonic() < end: pass"


def _busy_per_core() -> list[subprocess.Popen]:
    return [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(os.cpu_count() or 2)]


def _stop_all(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        p.kill()
    for p in procs:
        p.wait()


def test_lockstep_recording_under_cpu_stress_loses_nothing(tmp_path):
    sc = scenario_mod.load(SCENARIO).replace(duration_s=10.0)
    busy = _busy_per_core()
    try:
        graph, codes = launch.launch(sc, tmp_path, "lockstep", record=True,
                                     domain_id=next(_DOMAINS))
    finally:
        _stop_all(busy)
    assert codes == {"simulator": 0, "controller": 0, "recorder": 0}, codes
    assert graph.outcome.code == supervisor.EXIT_DONE, graph.outcome
    assert "bag complete" in graph.outcome.message
    assert sensor_gaps(graph.files.bag, 1_000_000, 0, 10_000_000_000) == {}
    with BagReader(graph.files.bag) as bag:
        for t in topics.SENSOR_TOPICS:
            assert bag.topics[t.name].message_count == 10_001, t.name


# -- monopod launch, supervised ---------------------------------------------------------------

def _children(pid: int) -> dict[str, int]:
    """Node processes started by ``pid``, by role (from their command lines)."""
    modules = {launch.SIM_MODULE: "simulator", launch.CONTROL_MODULE: "controller",
               launch.RECORD_MODULE: "recorder"}
    out = {}
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmd = (stat.parent / "cmdline").read_bytes().split(b"\0")
        except (OSError, IndexError, ValueError):
            continue
        if ppid == pid:
            for module, role in modules.items():
                if module.encode() in cmd:
                    out[role] = int(stat.parent.name)
    return out


def _start_launch(tmp_path: Path, duration_s: float) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "launch.log"
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    with log.open("w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "monopod_tools.cli", "launch", SCENARIO, "--duration",
             str(duration_s), "--out", str(tmp_path / "out"), "--domain-id",
             str(next(_DOMAINS))], stdout=f, stderr=subprocess.STDOUT, env=env)
    wait_for_log(log, SIMULATOR_RUNNING, 120.0, alive=lambda: proc.poll() is None)
    time.sleep(1.0)                        # a few strides into the run
    return proc, log


def _last_line(log: Path) -> str:
    return [ln for ln in log.read_text().splitlines() if ln.startswith("monopod launch: ")][-1]


@pytest.mark.parametrize("role", ["controller", "recorder", "simulator"])
def test_launch_names_a_killed_node_and_exits_3(tmp_path, role):
    proc, log = _start_launch(tmp_path, 30.0)
    try:
        pids = _children(proc.pid)
        assert set(pids) == {"simulator", "controller", "recorder"}, pids
        os.kill(pids[role], signal.SIGKILL)
        code = proc.wait(STOP_WAIT_S)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(STOP_WAIT_S)
    name = supervisor.NODE_NAMES[role]
    assert code == supervisor.EXIT_NODE_FAILED, log.read_text()
    assert _last_line(log) == (f"monopod launch: node failure: {name} ({role}) died: killed "
                               f"by SIGKILL; stopped the others"), log.read_text()
    assert "Traceback" not in log.read_text()
    assert not _children(proc.pid)          # every other node stopped


def test_launch_names_a_stopped_node(tmp_path):
    proc, log = _start_launch(tmp_path, 30.0)
    try:
        os.kill(_children(proc.pid)["controller"], signal.SIGSTOP)
        code = proc.wait(STOP_WAIT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == supervisor.EXIT_NODE_FAILED, log.read_text()
    assert "node failure: monopod_control (controller) is stopped" in _last_line(log)


def test_launch_ctrl_c_exits_130_with_a_closed_bag_of_whole_ticks(tmp_path):
    proc, log = _start_launch(tmp_path, 30.0)
    proc.send_signal(signal.SIGINT)
    code = proc.wait(STOP_WAIT_S)
    assert code == supervisor.EXIT_INTERRUPTED, log.read_text()
    assert _last_line(log) == "monopod launch: interrupted: the graph was stopped cleanly"
    bag = tmp_path / "out" / "bag"
    assert (bag / "metadata.yaml").is_file()
    assert sensor_gaps(bag, 1_000_000) == {}     # every topic up to the same last tick
    assert "Traceback" not in log.read_text()


def test_lockstep_simulator_ends_the_run_after_one_controller_timeout(tmp_path):
    sc = scenario_mod.load(SCENARIO).replace(duration_s=30.0)
    files = launch.write_params(sc, tmp_path, "lockstep", record=False)
    graph = launch.Graph(files, launch.graph_env(next(_DOMAINS), tmp_path))
    log = tmp_path / "graph.log"
    try:
        with log.open("w") as out:
            graph.start(record=False, stdout=out, stderr=subprocess.STDOUT)
        wait_for_log(log, SIMULATOR_RUNNING, 120.0)
        time.sleep(1.0)
        graph.processes["controller"].kill()
        killed = time.monotonic()
        code = graph.wait(STOP_WAIT_S)
        waited = time.monotonic() - killed
    finally:
        graph.stop()
    text = log.read_text()
    assert code == 3, text
    assert text.count("holding the safe command") == 1, text
    assert "ending the run" in text and "run ended by controller_lost" in text, text
    # One lockstep timeout (2 s) plus the end-of-run acknowledgements, not one per stride
    # (~70 strides left: >= 140 s); the bound leaves room for a loaded machine.
    assert waited < 60.0, waited


# -- stop signals during start-up -------------------------------------------------------------

def _node_commands(tmp_path: Path) -> dict[str, list[str]]:
    sc = scenario_mod.load(SCENARIO)
    control = tmp_path / "control.yaml"
    control.write_text(yaml.safe_dump({launch.CONTROL_NODE: {
        "ros__parameters": to_parameters(controller_setup(sc))}}))
    return {
        "sim": launch.node_command(launch.SIM_MODULE, "-p", f"scenario:={SCENARIO}",
                                   "-p", "startup_timeout_s:=1.0"),
        "control": launch.node_command(launch.CONTROL_MODULE, "--params-file", str(control)),
        "record": launch.node_command(launch.RECORD_MODULE, "-p",
                                      f"output:={tmp_path / 'bag'}"),
    }


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["TERM", "INT"])
@pytest.mark.parametrize("node", ["sim", "control", "record"])
def test_node_stops_cleanly_on_a_signal_during_start_up(tmp_path, node, sig):
    # Compiled modules cached first (the delays are meant to fall into the imports). Started
    # as launch starts nodes: with the stop signals blocked until the bootstrap's handler is
    # in place (test_stop_signals.py covers every moment from the first microsecond).
    importlib.import_module({"sim": launch.SIM_MODULE, "control": launch.CONTROL_MODULE,
                             "record": launch.RECORD_MODULE}[node])
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    for delay in (0.3, 1.0, 2.5):
        command = [a.replace("/bag", f"/bag{delay}") for a in _node_commands(tmp_path)[node]]
        with stop_signals.blocked():
            proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                                    stderr=subprocess.PIPE, text=True)
        time.sleep(delay)
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=STOP_WAIT_S)
        assert proc.returncode == 0, (delay, err)
        assert "Traceback" not in err and "RCLError" not in err, (delay, err)
