"""The node graph (simulator, controller, recorder) as separate processes (``monopod launch``).

Writes into the output directory: ``scenario.yaml`` (the run), ``monopod_sim.params.yaml`` and
``monopod_control.params.yaml`` (``--ros-args --params-file``; the controller's setup is built
exactly as the headless runner builds it, :func:`monopod_bringup.setups.controller_setup`), the
bag (``bag/``) and the ROS logs (``log/``). Every process gets the parent's environment (the
venv's library path) plus loopback-only DDS and a fresh ``ROS_DOMAIN_ID``, so concurrent graphs
never see each other. The graph ends when the simulator exits, when any node fails (:mod:`monopod_bringup.supervisor`
watches them all: death, stop, hang), or on Ctrl-C / SIGTERM: simulator first, then
controller, recorder last with SIGINT so that the bag is closed properly. The outcome (exit
code and one line) is ``graph.outcome``.

On a real ROS 2 install ``launch/monopod.launch.py`` (installed as
``share/monopod/launch/monopod.launch.py``) starts the same nodes.
"""
from __future__ import annotations

import dataclasses
import json
import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import yaml

from monopod_bringup import fastdds, supervisor
from monopod_bringup.params_files import CONTROL_NODE, DRIVER_NODE, SIM_NODE, node_parameters
from monopod_sim import scenario as scenario_mod

SIM_MODULE, CONTROL_MODULE, RECORD_MODULE, DRIVER_MODULE = (
    "monopod_sim.node", "monopod_control.node", "monopod_bag.record_node",
    "monopod_hardware.driver_node")
HARDWARE = ("sim", "mock")
"""``--hardware``: the simulator plays the robot, or the template driver on mock hardware."""
VIZ_MODULE, FOXGLOVE_MODULE = "monopod_viz.node", "monopod_viz.bridge_node"
VIZ_NODE = "monopod_viz"
# Domains launch picks from; 0 (the default everyone shares) is avoided on purpose.
DOMAIN_RANGE = (100, 199)
STOP_TIMEOUT_S = 15.0
CONTROL_RT_PRIORITY = 45   # below the simulator's (monopod_sim.realtime.DEFAULT_PRIORITY)
DRIVER_RT_PRIORITY = 50    # the mock driver: the simulator's (monopod_sim.realtime)
RECORD_RT_PRIORITY = 40    # below the controller's: in real time nothing waits for it
STOP_GRACE_S = 1.0
# The recorder writes a chunk within ~0.1 s of its newest message (stale-chunk flush), so a
# file unchanged for 0.5 s means nothing is arriving any more.
SETTLE_QUIET_S = 0.5
SETTLE_LIMIT_S = 30.0


@dataclass
class GraphFiles:
    """Files ``monopod launch`` writes before starting the nodes."""

    out: Path
    scenario: Path
    sim_params: Path
    control_params: Path
    bag: Path
    log_dir: Path
    driver_params: Path
    heartbeat_dir: Path
    sim_status: Path
    viz_params: Path | None = None


def write_params(sc: scenario_mod.Scenario, out: str | Path, mode: str = "lockstep",
                 record: bool = True, foxglove: bool = False,
                 **sim_parameters: object) -> GraphFiles:
    """Write the scenario and both nodes' params files into ``out``.

    ``sim_parameters`` adds or overrides simulator parameters (``command_timeout_s``, ...).
    The parameters are :func:`monopod_bringup.params_files.node_parameters` (the generator
    of the checked-in ``config/<body>.yaml`` files), one file per node.
    """
    out = Path(out)
    # Built (and checked: gait feasibility) before anything is written.
    params = node_parameters(sc, str((out / "scenario.yaml").resolve()), mode, record,
                             **sim_parameters)
    if mode == "realtime":
        # The consumer of the 1 kHz ticks is as time-critical as their producer (measured:
        # a normal-priority controller on a loaded machine misses decisions, the robot falls).
        params[CONTROL_NODE]["ros__parameters"]["realtime_priority"] = CONTROL_RT_PRIORITY
    out.mkdir(parents=True, exist_ok=True)
    files = GraphFiles(out, out / "scenario.yaml", out / f"{SIM_NODE}.params.yaml",
                       out / f"{CONTROL_NODE}.params.yaml", out / "bag", out / "log",
                       out / f"{DRIVER_NODE}.params.yaml", out / "log" / "heartbeat",
                       out / "log" / f"{SIM_NODE}.status.json")
    files.scenario.write_text(sc.to_yaml())
    if "wait_for_subscribers" not in sim_parameters:
        # node_parameters counts the controller and the recorder; launch also starts the viz
        # node and, with --foxglove, the bridge, which subscribe to the sensors too.
        params[SIM_NODE]["ros__parameters"]["wait_for_subscribers"] = \
            sensor_subscribers(record, foxglove)
    for path, node in ((files.sim_params, SIM_NODE), (files.control_params, CONTROL_NODE),
                       (files.driver_params, DRIVER_NODE)):
        path.write_text(yaml.safe_dump({node: params[node]}, sort_keys=False))
    files.viz_params = out / f"{VIZ_NODE}.params.yaml"
    files.viz_params.write_text(yaml.safe_dump({VIZ_NODE: {"ros__parameters": {
        **viz_parameters(sc), "wait_for_tf_subscribers": int(record)}}}, sort_keys=False))
    return files


def sensor_subscribers(record: bool, foxglove: bool) -> int:
    """Subscribers of each sensor topic in a launched graph: controller, viz node, recorder,
    Foxglove bridge."""
    return 2 + int(record) + int(foxglove)


def viz_parameters(sc: scenario_mod.Scenario) -> dict:
    """The viz node's parameters: the scenario's robot (its URDF) and contact rule."""
    rule = sc.contact_thresholds
    return {"robot": dataclasses.asdict(sc.robot), "touchdown_N": float(rule.touchdown_N),
            "liftoff_N": float(rule.liftoff_N)}


def graph_env(domain_id: int, log_dir: str | Path,
              heartbeat_dir: str | Path | None = None) -> dict[str, str]:
    """The parent's environment with loopback-only DDS in domain ``domain_id``, FastDDS's
    fast-repair profile (:mod:`monopod_bringup.fastdds`, unless the user set one) and the
    nodes' heartbeat directory (:data:`monopod_msgs_py.node_main.HEARTBEAT_ENV`)."""
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(domain_id),
               ROS_LOG_DIR=str(log_dir))
    if fastdds.PROFILES_ENV not in env:
        Path(log_dir).mkdir(parents=True, exist_ok=True)
        env[fastdds.PROFILES_ENV] = str(fastdds.write_profile(Path(log_dir) / "fastdds.xml"))
    env.pop("MONOPOD_HEARTBEAT_DIR", None)
    if heartbeat_dir is not None:
        env["MONOPOD_HEARTBEAT_DIR"] = str(heartbeat_dir)
    return env


def node_command(module: str, *ros_args: str) -> list[str]:
    """Command line starting a node module with this interpreter."""
    return [sys.executable, "-m", module, "--ros-args", *ros_args]


@dataclass
class Graph:
    """The running processes of one graph (simulator, controller, optional recorder)."""

    files: GraphFiles
    env: dict[str, str]
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)
    hardware: str = "sim"
    outcome: supervisor.Outcome | None = None
    sensor_rate_hz: float = 1000.0
    recorder_priority: int = 0

    def start(self, record: bool, record_topics: Sequence[str] = (),
              foxglove_port: int | None = None, **popen: object) -> None:
        """Start recorder, viz node, bridge and controller, then the simulator (it waits for
        subscribers).

        ``record_topics`` limits the recording to these topics (default: all of the contract);
        ``foxglove_port`` starts the Foxglove bridge on that port.
        """
        f = self.files
        commands = {}
        if record:
            topic_args = ("-p", "topics:=" + json.dumps(list(record_topics))) \
                if record_topics else ()
            commands["recorder"] = node_command(RECORD_MODULE, "-p", f"output:={f.bag}",
                                                "-p", f"sensor_rate_hz:={self.sensor_rate_hz!r}",
                                                "-p", f"realtime_priority:="
                                                      f"{self.recorder_priority}", *topic_args)
        f.heartbeat_dir.mkdir(parents=True, exist_ok=True)
        f.sim_status.unlink(missing_ok=True)
        commands["viz"] = node_command(VIZ_MODULE, "--params-file", str(f.viz_params))
        if foxglove_port is not None:
            commands["foxglove"] = node_command(FOXGLOVE_MODULE, "-p", f"port:={foxglove_port}")
        commands["controller"] = node_command(CONTROL_MODULE, "--params-file",
                                              str(f.control_params))
        # The robot's side: the simulator, or the template driver on mock hardware (it runs
        # in real time; "simulator" names that process either way).
        commands["simulator"] = (
            # The status file is launch's plumbing, not configuration: on the command line, so
            # the params file stays the checked-in config/<body>.yaml.
            node_command(SIM_MODULE, "--params-file", str(f.sim_params), "-p",
                         f"status_file:={f.sim_status.resolve()}") if self.hardware == "sim"
            else node_command(DRIVER_MODULE, "--params-file", str(f.driver_params), "-p",
                              f"wait_for_subscribers:="
                              f"{sensor_subscribers(record, foxglove_port is not None)}",
                              "-p", f"report_file:={driver_report(f).resolve()}",
                              "-p", f"realtime_priority:={DRIVER_RT_PRIORITY}"))
        for name, cmd in commands.items():
            # Own session: a terminal's Ctrl-C reaches only us, and we stop the nodes in order.
            self.processes[name] = subprocess.Popen(cmd, env=self.env, start_new_session=True,
                                                    **popen)

    def wait(self, timeout_s: float | None = None) -> int:
        """Wait for the simulator to exit; its exit code."""
        return self.processes["simulator"].wait(timeout_s)

    def settle(self) -> None:
        """After the run: wait until the recorder's file stops growing, i.e. until a recorder
        (and the viz node whose output it records) that lags on a loaded machine has taken
        what the controller's and viz node's writers still hold; they lose it when they exit.
        Without a recorder, a fixed grace period for the viz node."""
        proc = self.processes.get("recorder")
        if proc is None:
            time.sleep(STOP_GRACE_S)
            return
        mcap = self.files.bag / f"{self.files.bag.name}_0.mcap"
        deadline = time.monotonic() + SETTLE_LIMIT_S
        size, quiet_since = -1, time.monotonic()
        while time.monotonic() < deadline and proc.poll() is None:
            now_size = mcap.stat().st_size if mcap.is_file() else -1
            if now_size != size:
                size, quiet_since = now_size, time.monotonic()
            elif time.monotonic() - quiet_since >= SETTLE_QUIET_S:
                return
            time.sleep(0.05)

    def stop(self) -> dict[str, int]:
        """SIGINT each process still running (simulator, controller, recorder); exit codes."""
        codes = {}
        if self.processes.get("simulator") is not None and \
                self.processes["simulator"].poll() is not None:
            self.settle()
        for name in ("simulator", "controller", "viz", "foxglove", "recorder"):
            proc = self.processes.get(name)
            if proc is None:
                continue
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
                proc.send_signal(signal.SIGCONT)     # a stopped node must run to stop
                try:
                    proc.wait(STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
            codes[name] = proc.returncode
        return codes


def driver_report(files: GraphFiles) -> Path:
    """The mock driver's report (``report_file``): its first tick's stamp and tick count
    date the run for the bag check, as the simulator's status file does."""
    return files.log_dir / f"{DRIVER_NODE}.report.json"


def _terminate(signum: int, frame: object) -> None:
    # SIGTERM to launch (systemd, ros2 launch, a CI timeout) stops the graph as Ctrl-C does;
    # the default action would orphan the nodes, which run in their own sessions.
    raise KeyboardInterrupt


def conclude(graph: Graph, problem: str | None, codes: dict[str, int],
             record: bool) -> supervisor.Outcome:
    """The run's outcome; a recorded bag is checked for every tick the simulator published."""
    status = supervisor.sim_status(graph.files.sim_status)
    period = round(1e9 / graph.sensor_rate_hz)
    first: int | None = 0                  # the simulator stamps tick 0 with 0
    if graph.hardware != "sim" and not status and codes.get("simulator") in (0, 1):
        # The mock driver writes no status file: its exit code and its report (epoch stamps:
        # tick 0 is the release's wall clock) are all there is.
        status = {"status": "driver finished" if codes["simulator"] == 0 else "driver failed"}
        report = supervisor.sim_status(driver_report(graph.files))
        first = None                       # without a report: the bag's earliest stamp
        if report.get("ticks", 0) > 0:
            first = int(report["origin_ns"])
            status["last_stamp_ns"] = first + (int(report["ticks"]) - 1) * period
    gaps = None
    if record and problem is None and codes.get("recorder") == 0 and status:
        from monopod_bag.completeness import sensor_gaps
        last = status.get("last_stamp_ns", -1)
        gaps = sensor_gaps(graph.files.bag, period, first, last if last >= 0 else None)
    return supervisor.conclude(problem, codes, status, gaps)


def launch(sc: scenario_mod.Scenario, out: str | Path, mode: str = "lockstep",
           record: bool = True, domain_id: int | None = None,
           record_topics: Sequence[str] = (), hardware: str = "sim",
           foxglove_port: int | None = None) -> tuple[Graph, dict[str, int]]:
    """Run a whole graph until the simulator (or the driver) exits, a node fails, or Ctrl-C
    / SIGTERM; the graph (its ``outcome``: exit code and one line,
    :mod:`monopod_bringup.supervisor`) and each node's exit code.

    ``record_topics`` limits the recording (default: every contract topic); ``hardware``
    is one of :data:`HARDWARE` (``mock`` always runs in real time); ``foxglove_port`` also
    serves every topic to Foxglove on that port.
    """
    if hardware not in HARDWARE:
        raise ValueError(f"hardware must be one of {HARDWARE}, got {hardware!r}")
    # The mock driver runs in real time: controller and recorder get the realtime mode's
    # scheduling (SCHED_FIFO below the robot's side).
    realtime = mode == "realtime" or hardware == "mock"
    files = write_params(sc, out, "realtime" if realtime else mode, record,
                         foxglove_port is not None)
    domain = domain_id if domain_id is not None else random.randint(*DOMAIN_RANGE)
    graph = Graph(files, graph_env(domain, files.log_dir, files.heartbeat_dir),
                  hardware=hardware, sensor_rate_hz=sc.sensors.rate_hz,
                  recorder_priority=RECORD_RT_PRIORITY if realtime else 0)
    files.log_dir.mkdir(exist_ok=True)
    print(f"monopod launch: {sc.name} ({mode if hardware == 'sim' else 'mock hardware'}, "
          f"{sc.duration_s:g} s) in ROS_DOMAIN_ID={domain}, "
          f"files in {files.out}", flush=True)
    problem, interrupted = None, False
    # SIGTERM (systemd, ros2 launch) stops the graph like Ctrl-C; signal handlers can only be
    # set from the main thread (a caller may run the graph in a thread of its own).
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        try:
            graph.start(record, record_topics, foxglove_port)
            if foxglove_port is not None:
                print(f"monopod launch: Foxglove: open ws://127.0.0.1:{foxglove_port}",
                      flush=True)
            problem = supervisor.Supervisor(graph, files.heartbeat_dir).watch()
            if problem is not None:
                print(f"monopod launch: {problem}; stopping the graph", file=sys.stderr,
                      flush=True)
        except KeyboardInterrupt:
            interrupted = True
            print("monopod launch: interrupted, stopping the graph", file=sys.stderr,
                  flush=True)
        finally:
            codes = graph.stop()
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
    graph.outcome = (supervisor.Outcome(supervisor.EXIT_INTERRUPTED,
                                        "interrupted: the graph was stopped cleanly")
                     if interrupted else conclude(graph, problem, codes, record))
    return graph, codes
