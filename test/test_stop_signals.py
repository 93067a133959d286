"""SIGINT / SIGTERM at any moment: launch and every node stop without a traceback, in time.

* every node, started as ``monopod launch`` starts it, stops with exit code 0, no traceback,
  within :data:`STOP_BOUND_S` of a signal at a random moment of its life (20 moments per
  node, from its first microsecond on: interpreter start-up, imports, rclpy.init, running);
* ``monopod launch`` signalled at a random moment of its life from its first line on (its own
  imports, the nodes' start-up, the run) exits 130 with one line and no traceback, and every
  node it started is gone within :data:`STOP_BOUND_S` of the signal;
* a node stopped by a signal sent to *it* mid-run is a node failure named on launch's line
  (exit 3), the viz node like any other;
* the outcome lines (pure): "stopped cleanly" only when every node exited with 0.

The moments are drawn from a fixed seed (a failure is reproducible); processes run a few at
a time to keep the total time modest. Graphs use ROS_DOMAIN_ID ``MONOPOD_GRAPH_DOMAIN_BASE``
+ 50..69.
"""
from __future__ import annotations

import concurrent.futures
import itertools
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from monopod_bringup import launch, supervisor
from monopod_msgs_py import stop_signals
from monopod_sim import scenario as scenario_mod
from processes import SIMULATOR_RUNNING, wait_for_log

SCENARIO = "fig4-mars-rough"
MOMENTS = 20
STOP_BOUND_S = 2.0
LIFE_S = 3.0           # moments drawn in [0, LIFE_S) after the start: start-up and running
PARALLEL = 4
_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 50, _BASE + 70))


def _moments(seed: int) -> list[tuple[float, int]]:
    """(delay [s], signal): a quarter within the first 0.1 s, the rest over the life."""
    rng = random.Random(seed)
    sigs = itertools.cycle([signal.SIGINT, signal.SIGTERM])
    return [(rng.uniform(0.0, 0.1) if i < MOMENTS // 4 else rng.uniform(0.0, LIFE_S),
             next(sigs)) for i in range(MOMENTS)]


def _commands(tmp: Path) -> dict[str, list[str]]:
    """Each node's command line and parameters as ``monopod launch`` writes them."""
    files = launch.write_params(scenario_mod.load(SCENARIO), tmp)
    return {
        "sim": launch.node_command(launch.SIM_MODULE, "--params-file", str(files.sim_params)),
        "control": launch.node_command(launch.CONTROL_MODULE, "--params-file",
                                       str(files.control_params)),
        "record": launch.node_command(launch.RECORD_MODULE, "-p", f"output:={tmp}/BAG"),
        "viz": launch.node_command(launch.VIZ_MODULE, "--params-file", str(files.viz_params)),
        "driver": launch.node_command(launch.DRIVER_MODULE, "--params-file",
                                      str(files.driver_params)),
        # as monopod launch starts it: the viz node in the recorder's process
        "record_viz": launch.node_command(launch.RECORD_MODULE, "-p", f"output:={tmp}/BAG",
                                          "-p", f"viz_params_file:={files.viz_params}"),
    }


def _signal_node(command: list[str], env: dict[str, str], delay: float,
                 sig: int) -> tuple[int | None, float, str]:
    """Start ``command`` as launch does, signal it after ``delay``; (exit code, seconds from
    the signal to its exit, stderr)."""
    with stop_signals.blocked():
        proc = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(delay)
    sent = time.monotonic()
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return None, time.monotonic() - sent, err
    return proc.returncode, time.monotonic() - sent, err


NODES = ["sim", "control", "record", "viz", "driver", "record_viz"]


@pytest.mark.parametrize("node", NODES)
def test_node_stops_cleanly_at_any_moment(tmp_path, node):
    seed = NODES.index(node)
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    commands = _commands(tmp_path)
    runs = []
    with concurrent.futures.ThreadPoolExecutor(PARALLEL) as pool:
        for i, (delay, sig) in enumerate(_moments(seed)):
            command = [a.replace("/BAG", f"/bag{i}") for a in commands[node]]
            runs.append((delay, sig, pool.submit(_signal_node, command, env, delay, sig)))
    bad = []
    for delay, sig, future in runs:
        code, took, err = future.result()
        if code != 0 or took > STOP_BOUND_S or "Traceback" in err or "RCLError" in err:
            bad.append((f"{signal.Signals(sig).name} at {delay:.3f} s", code, f"{took:.2f} s",
                        err[-400:]))
    assert not bad, bad


def _descendants(pid: int) -> set[int]:
    """Processes whose parent is ``pid``."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.add(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _module(pid: int) -> str:
    """The node module process ``pid`` runs (its command line's module argument)."""
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace").split("\0")
    except OSError:
        return "?"
    return next((a for a in args if a.startswith("monopod_")), " ".join(args[:3]))


def _catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a handler for SIGTERM (SigCgt in /proc/<pid>/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next((int(ln.split()[1], 16) for ln in status.splitlines()
                 if ln.startswith("SigCgt:")), 0)
    return bool(mask >> (signal.SIGTERM - 1) & 1)


def _popen_launch(tmp: Path, *args: str, **popen) -> tuple[subprocess.Popen, Path]:
    """``monopod launch SCENARIO --duration 30`` into ``tmp/out`` in a domain of this module,
    output (unbuffered) to ``tmp/launch.log``; (process, log)."""
    log = tmp / "launch.log"
    with log.open("w") as f:
        proc = subprocess.Popen(
            [sys.executable, "-m", "monopod_tools.cli", "launch", SCENARIO, "--duration", "30",
             "--out", str(tmp / "out"), "--domain-id", str(next(_DOMAINS)), *args],
            stdout=f, stderr=subprocess.STDOUT, env=dict(os.environ, PYTHONUNBUFFERED="1"),
            **popen)
    return proc, log


def _signal_launch(tmp: Path, delay: float, sig: int) -> tuple[int | None, float, str, list]:
    """``monopod launch`` signalled after ``delay``; (exit code, seconds from the signal
    until launch and every node it started are gone, its output, nodes' logs with a
    traceback)."""
    tmp.mkdir(parents=True)
    proc, log = _popen_launch(tmp)
    children: set[int] = set()
    # Moment 0 is the CLI's first line (its SIGTERM handler in place): before it, the
    # interpreter's own start-up (site, .pth files) follows Python's defaults, a window no
    # program can close for a process a shell starts (README, docs/architecture.md).
    while not _catches_sigterm(proc.pid) and proc.poll() is None:
        time.sleep(0.001)
    start = time.monotonic()
    while time.monotonic() - start < delay:
        children |= _descendants(proc.pid)
        time.sleep(0.01)
    sent = time.monotonic()
    proc.send_signal(sig)
    while time.monotonic() - sent < 30 and (proc.poll() is None or any(map(_alive, children))):
        children |= _descendants(proc.pid) if proc.poll() is None else set()
        time.sleep(0.01)
    took = time.monotonic() - sent
    if proc.poll() is None:
        proc.kill()
    code = proc.wait()
    logs = [p.name for p in (tmp / "out" / "log").rglob("*") if p.is_file()
            and "Traceback" in p.read_text(errors="replace")] if (tmp / "out").is_dir() else []
    return code, took, log.read_text(), logs


def test_launch_stops_at_any_moment_with_exit_130(tmp_path):
    runs = []
    with concurrent.futures.ThreadPoolExecutor(2) as pool:
        for i, (delay, sig) in enumerate(_moments(10)):
            # Launch lives longer than a node before its run starts: moments over 2 x LIFE_S.
            delay = delay * 2
            runs.append((delay, sig, pool.submit(_signal_launch, tmp_path / str(i), delay, sig)))
    bad = []
    for delay, sig, future in runs:
        code, took, text, logs = future.result()
        lines = [ln for ln in text.splitlines() if ln.startswith("monopod launch: interrupted")
                 or ln == "monopod: interrupted"]
        if code != 130 or took > STOP_BOUND_S or "Traceback" in text or logs or not lines:
            bad.append((f"{signal.Signals(sig).name} at {delay:.3f} s", code, f"{took:.2f} s",
                        logs, text[-600:]))
    assert not bad, bad


def test_launch_stops_on_sigint_when_started_with_sigint_ignored(tmp_path):
    """A shell script's background job (a CI runner's `make test`) inherits SIGINT ignored,
    and Python keeps it so: a launch signalled before its graph handler was in once ran its
    whole scenario. The CLI handles SIGINT from its first line whatever it inherited."""
    proc, log = _popen_launch(
        tmp_path, preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    while not _catches_sigterm(proc.pid) and proc.poll() is None:
        time.sleep(0.001)
    time.sleep(0.05)            # the CLI's imports: before launch's own handler
    proc.send_signal(signal.SIGINT)
    try:
        code = proc.wait(STOP_BOUND_S + 1.0)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"launch ignored SIGINT: {log.read_text()[-400:]}") from None
    assert code == 130, log.read_text()
    assert "Traceback" not in log.read_text()


# A command whose work calls back from C into Python (numba's compiler does, through ctypes)
# and is signalled inside the callback.
_CALLBACK_COMMAND = """
import ctypes, os, signal, sys, time
from monopod_tools import cli, errors

def work(args):
    def inside():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(0.05)                  # the handler runs here, inside the callback
    ctypes.CFUNCTYPE(None)(inside)()
    time.sleep(5.0)                       # the rest of the command
    return 0

def parser():
    p = errors.OneLineParser(prog="monopod")
    p.add_subparsers(dest="command").add_parser("probe").set_defaults(func=work)
    return p

cli.build_parser = parser
sys.exit(cli.main(["probe"]))
"""


def test_a_signal_inside_a_callback_from_c_still_stops_the_command():
    """A KeyboardInterrupt raised inside a ctypes callback cannot unwind: Python printed it
    ("Exception ignored ...", a traceback) and the command ran on (CI: a launch signalled
    while numba compiled ran its whole 30 s scenario). The CLI delivers it again."""
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", _CALLBACK_COMMAND], capture_output=True,
                          text=True, timeout=30)
    took = time.monotonic() - start
    assert done.returncode == 130, done.stderr
    assert done.stderr.splitlines() == ["monopod probe: interrupted"], done.stderr
    assert took < 5.0, took


def test_a_graph_signalled_before_its_handler_was_in_starts_no_node(tmp_path):
    """A stop the command line's handler recorded, whose interrupt was then swallowed, stops
    the graph before its first node (a process of its own: the record is process-wide)."""
    code = f"""
import signal
from monopod_bringup import launch
from monopod_msgs_py import stop_signals
from monopod_sim import scenario
stop_signals.record(signal.SIGTERM)
graph, codes = launch.launch(scenario.load({SCENARIO!r}), {str(tmp_path)!r})
print(graph.outcome.code, sorted(graph.processes), codes)
"""
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines()[-1] == "130 [] {}", done.stdout
    assert "monopod launch: interrupted (SIGTERM)" in done.stderr, done.stderr


DRIVER_RELEASED = "[monopod_driver]: released: "


def _start_launch(tmp_path: Path, hardware: str = "sim") -> tuple[subprocess.Popen, Path]:
    proc, log = _popen_launch(tmp_path, "--hardware", hardware)
    wait_for_log(log, SIMULATOR_RUNNING if hardware == "sim" else DRIVER_RELEASED, 120.0,
                 alive=lambda: proc.poll() is None)
    time.sleep(0.7)
    return proc, log


@pytest.mark.parametrize("role", ["simulator", "recorder", "controller", "mock driver"])
def test_a_node_stopped_by_its_own_signal_is_a_named_failure(tmp_path, role):
    # (the recorder's process runs the viz node too)
    module = {"simulator": launch.SIM_MODULE, "recorder": launch.RECORD_MODULE,
              "controller": launch.CONTROL_MODULE, "mock driver": launch.DRIVER_MODULE}[role]
    hardware = "mock" if role == "mock driver" else "sim"
    proc, log = _start_launch(tmp_path, hardware)
    try:
        pid = next(p for p in _descendants(proc.pid)
                   if module.encode() in Path(f"/proc/{p}/cmdline").read_bytes().split(b"\0"))
        os.kill(pid, signal.SIGTERM)
        code = proc.wait(60)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.wait(60)
    text = log.read_text()
    last = [ln for ln in text.splitlines() if ln.startswith("monopod launch: ")][-1]
    assert code == supervisor.EXIT_NODE_FAILED, text
    if hardware == "mock":      # the robot's side (role "simulator") is the driver
        name, role = launch.DRIVER_NODE, "simulator"
    else:
        name = supervisor.NODE_NAMES[role]
    assert last.startswith(f"monopod launch: node failure: {name} ({role})"), last
    assert "Traceback" not in text


@pytest.mark.parametrize("moment", ["start-up", "running"])
def test_nodes_stop_when_launch_is_killed(tmp_path, moment):
    """SIGKILL (or the OOM killer) gives launch no chance to stop its nodes; they run in
    sessions of their own and would be orphaned. Each stops itself (parent-death signal)."""
    proc, log = _popen_launch(tmp_path)
    try:
        if moment == "running":
            wait_for_log(log, SIMULATOR_RUNNING, 120.0, alive=lambda: proc.poll() is None)
        else:                   # the first node started, the others not yet
            deadline = time.monotonic() + 60.0
            while not _descendants(proc.pid) and time.monotonic() < deadline:
                time.sleep(0.001)
        children = _descendants(proc.pid)
        assert children, log.read_text()
    finally:
        proc.kill()
        proc.wait()
    deadline = time.monotonic() + STOP_BOUND_S
    while any(map(_alive, children)) and time.monotonic() < deadline:
        time.sleep(0.01)
    left = {pid: _module(pid) for pid in children if _alive(pid)}
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"nodes still running {STOP_BOUND_S} s after launch was killed: {left}"


def test_outcome_says_stopped_cleanly_only_when_every_node_was():
    clean = supervisor.interrupted({"simulator": 0, "controller": 0, "recorder": 0})
    assert clean == supervisor.Outcome(130, "interrupted: the graph was stopped cleanly")
    unclean = supervisor.interrupted({"simulator": 0, "controller": -9, "viz": 1})
    assert unclean.code == 130
    assert unclean.message == ("interrupted: the graph was stopped; not cleanly: "
                               "monopod_control (controller) killed by SIGKILL, "
                               "monopod_viz (viz) exit code 1")


def test_a_simulator_interrupted_mid_run_is_not_done():
    status = {"status": "interrupted", "t_s": 0.687, "last_stamp_ns": 687_000_000}
    out = supervisor.conclude(None, {"simulator": 0, "controller": 0, "recorder": 0}, status, {})
    assert out.code == supervisor.EXIT_NODE_FAILED
    assert out.message == ("node failure: monopod_sim (simulator) was stopped by a signal "
                           "before the scenario's end at t=0.687 s; stopped the others")
