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

import os
import random
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import yaml

from monopod_bag.completeness import sensor_gaps
from monopod_bringup import fastdds, graph_nodes, supervisor
from monopod_bringup.graph_nodes import CONTROL_NODE, DRIVER_NODE, SIM_NODE, VIZ_NODE
from monopod_bringup.params_files import node_parameters
from monopod_msgs_py import stop_signals
from monopod_sim import scenario as scenario_mod

SIM_MODULE, CONTROL_MODULE, RECORD_MODULE, DRIVER_MODULE = (
    "monopod_sim.node", "monopod_control.node", "monopod_bag.record_node",
    "monopod_hardware.driver_node")
HARDWARE = ("sim", "mock")
"""``--hardware``: the simulator plays the robot, or the template driver on mock hardware."""
VIZ_MODULE, FOXGLOVE_MODULE = "monopod_viz.node", "monopod_viz.bridge_node"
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
    viz_params: Path

    def params_file(self, node: str) -> Path:
        """The params file of node ``node`` (its section only)."""
        return self.out / f"{node}.params.yaml"


def write_params(sc: scenario_mod.Scenario, out: str | Path, mode: str = "lockstep",
                 record: bool = True, foxglove: bool = False,
                 **sim_parameters: object) -> GraphFiles:
    """Write the scenario and every node's params file into ``out``.

    Each file holds the node's section of :func:`monopod_bringup.params_files.node_parameters`
    (the generator of the checked-in ``config/<body>.yaml`` files) plus its wiring in a graph
    with (``record``) or without a recorder and (``foxglove``) the Foxglove bridge, from the
    graph description (:func:`monopod_bringup.graph_nodes.graph_nodes`, as the launch file
    passes it). ``sim_parameters`` adds or overrides simulator parameters
    (``command_timeout_s``, ``wait_for_subscribers``, ...).
    """
    out = Path(out)
    # Built (and checked: gait feasibility) before anything is written.
    params = node_parameters(sc, str((out / "scenario.yaml").resolve()), mode,
                             **sim_parameters)
    if mode == "realtime":
        # The consumer of the 1 kHz ticks is as time-critical as their producer (measured:
        # a normal-priority controller on a loaded machine misses decisions, the robot falls).
        params[CONTROL_NODE]["ros__parameters"]["realtime_priority"] = CONTROL_RT_PRIORITY
    for hardware in graph_nodes.HARDWARE_CHOICES:
        for spec in graph_nodes.graph_nodes(hardware, record, foxglove=foxglove):
            if spec.uses_params_file:
                section = params[spec.name]["ros__parameters"]
                for key, value in spec.parameters.items():
                    section.setdefault(key, value)      # an explicit sim_parameters wins
    out.mkdir(parents=True, exist_ok=True)
    files = GraphFiles(out, out / "scenario.yaml", out / f"{SIM_NODE}.params.yaml",
                       out / f"{CONTROL_NODE}.params.yaml", out / "bag", out / "log",
                       out / f"{DRIVER_NODE}.params.yaml", out / "log" / "heartbeat",
                       out / "log" / f"{SIM_NODE}.status.json",
                       out / f"{VIZ_NODE}.params.yaml")
    files.scenario.write_text(sc.to_yaml())
    for node in graph_nodes.SECTIONS:
        files.params_file(node).write_text(yaml.safe_dump({node: params[node]}, sort_keys=False))
    return files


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


def _ros_value(value: object) -> str:
    """A parameter value as ``-p NAME:=VALUE`` text (rcl reads it as YAML)."""
    return yaml.safe_dump(value, default_flow_style=True, width=2**20).removesuffix(
        "\n...\n").strip()


def node_command(module: str, *ros_args: str) -> list[str]:
    """Command line starting a node module with this interpreter: ``python -m module`` with
    the stop handler installed before the module's package is imported
    (:data:`monopod_msgs_py.stop_signals.BOOTSTRAP`)."""
    return [sys.executable, "-c", stop_signals.BOOTSTRAP, module, "--ros-args", *ros_args]


@dataclass
class Graph:
    """The running processes of one graph (simulator, controller, optional recorder)."""

    files: GraphFiles
    env: dict[str, str]
    processes: dict[str, subprocess.Popen] = field(default_factory=dict)
    hardware: str = "sim"
    outcome: supervisor.Outcome | None = None
    sensor_rate_hz: float = 1000.0
    names: dict[str, str] = field(default_factory=dict)
    """ROS node name of each role (the heartbeat file's name)."""
    recorder_priority: int = 0
    """SCHED_FIFO priority of the recorder (0: normal scheduling)."""

    def start(self, record: bool, record_topics: Sequence[str] = (),
              foxglove_port: int | None = None, stop: Callable[[], bool] = lambda: False,
              **popen: object) -> None:
        """Start the nodes of the graph description (:func:`graph_nodes.graph_nodes`):
        recorder, viz node, bridge and controller, then the simulator (it waits for
        subscribers), each with its params file.

        ``record_topics`` limits the recording to these topics (default: all of the contract);
        ``foxglove_port`` starts the Foxglove bridge on that port; once ``stop()`` is true
        no further node is started.
        """
        self.files.heartbeat_dir.mkdir(parents=True, exist_ok=True)
        self.files.sim_status.unlink(missing_ok=True)
        for role, cmd in self.commands(record, record_topics, foxglove_port).items():
            if stop():
                return
            # Own session: a terminal's Ctrl-C reaches only us, and we stop the nodes in order.
            # Started with SIGINT / SIGTERM blocked: the node unblocks them once its handler is
            # in place (stop_signals), so no moment of its start-up is unguarded.
            # And told to stop when launch dies, whatever kills it (stop_signals.follow_launcher).
            env = {**self.env, stop_signals.LAUNCHER_ENV: str(os.getpid())}
            with stop_signals.blocked():
                self.processes[role] = subprocess.Popen(cmd, env=env, start_new_session=True,
                                                        **popen)

    def commands(self, record: bool, record_topics: Sequence[str] = (),
                 foxglove_port: int | None = None) -> dict[str, list[str]]:
        """The command line of each node, by role, in start order (:meth:`start`); fills
        :attr:`names`."""
        f = self.files
        specs = graph_nodes.graph_nodes(self.hardware, record, str(f.bag),
                                        foxglove=foxglove_port is not None,
                                        viz_params_file=str(f.params_file(VIZ_NODE)))
        # What only launch knows: the run's tick rate, the port, the status file (launch's
        # plumbing, not configuration: the params files stay the checked-in config's).
        extra = {"recorder": {"sensor_rate_hz": self.sensor_rate_hz,
                              "realtime_priority": self.recorder_priority,
                              **({"topics": list(record_topics)} if record_topics else {})},
                 "foxglove": {"port": foxglove_port},
                 "simulator": {"status_file": str(f.sim_status.resolve())}
                 if self.hardware == "sim" else {"report_file": str(driver_report(f).resolve()),
                                                 "realtime_priority": DRIVER_RT_PRIORITY}}
        commands = {}
        for spec in specs:
            args = ["--params-file", str(f.params_file(spec.name))] if spec.uses_params_file \
                else []
            given = {**({} if spec.uses_params_file else spec.parameters),
                     **extra.get(spec.role, {})}
            for name, value in given.items():
                args += ["-p", f"{name}:={_ros_value(value)}"]
            self.names[spec.role] = spec.name
            commands[spec.role] = node_command(spec.module, *args)
        return commands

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
        """SIGINT each process still running; exit codes by role.

        The simulator, controller, viz node and bridge are stopped together, the recorder
        after them, so that it records what they published to the end (the simulator waits
        for it) and closes the bag.
        """
        if self.processes.get("simulator") is not None and \
                self.processes["simulator"].poll() is not None:
            self.settle()
        first = [n for n in ("simulator", "controller", "viz", "foxglove") if n in self.processes]
        _stop_processes([self.processes[n] for n in first])
        if "recorder" in self.processes:
            _stop_processes([self.processes["recorder"]])
        return {name: self.processes[name].returncode
                for name in ("simulator", "controller", "viz", "foxglove", "recorder")
                if name in self.processes}


def _stop_processes(procs: list[subprocess.Popen]) -> None:
    """SIGINT every process still running, then wait for all (SIGKILL after
    :data:`STOP_TIMEOUT_S`)."""
    for proc in procs:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.send_signal(signal.SIGCONT)         # a stopped node must run to stop
    deadline = time.monotonic() + STOP_TIMEOUT_S
    for proc in procs:
        try:
            proc.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def driver_report(files: GraphFiles) -> Path:
    """The mock driver's report (``report_file``): its first tick's stamp and tick count
    date the run for the bag check, as the simulator's status file does."""
    return files.log_dir / f"{DRIVER_NODE}.report.json"


def conclude(graph: Graph, problem: str | None, codes: dict[str, int],
             record: bool) -> supervisor.Outcome:
    """The run's outcome; a recorded bag is checked for every tick the simulator published."""
    status = supervisor.sim_status(graph.files.sim_status)
    period = round(1e9 / graph.sensor_rate_hz)
    first: int | None = 0                  # the simulator stamps tick 0 with 0
    if graph.hardware != "sim" and not status and codes.get("simulator") in (0, 1):
        # The mock driver writes no status file: its exit code and its report (epoch stamps:
        # tick 0 is the release's wall clock) are all there is.
        report = supervisor.sim_status(driver_report(graph.files))
        status = {"status": "interrupted" if report.get("status") == "interrupted" else
                  "driver finished" if codes["simulator"] == 0 else "driver failed",
                  "node": DRIVER_NODE}
        first = None                       # without a report: the bag's earliest stamp
        if report.get("ticks", 0) > 0:
            first = int(report["origin_ns"])
            status["last_stamp_ns"] = first + (int(report["ticks"]) - 1) * period
            status["t_s"] = (int(report["ticks"]) - 1) * period / 1e9
    gaps = None
    if record and problem is None and codes.get("recorder") == 0 and status \
            and status["status"] != "interrupted":      # an interrupted run is not checked
        last = status.get("last_stamp_ns", -1)
        gaps = sensor_gaps(graph.files.bag, period, first, last if last >= 0 else None)
    return supervisor.conclude(problem, codes, status, gaps, graph.files.bag)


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
    problem = None
    # SIGINT and SIGTERM (Ctrl-C, systemd, ros2 launch, a CI timeout) stop the graph; the
    # handler only records them (an exception raised at a random point could skip the stop,
    # and the nodes, in their own sessions, would be orphaned). One recorded before (the
    # command line's handler: its interrupt can be swallowed, e.g. inside numba's compiler)
    # stops it too. Signal handlers can only be set from the main thread (a caller may run
    # the graph in a thread of its own).
    interrupted = stop_signals.requested
    main_thread = threading.current_thread() is threading.main_thread()
    previous = {}
    if main_thread:
        with stop_signals.blocked():
            for sig in stop_signals.STOP_SIGNALS:
                previous[sig] = signal.signal(sig, lambda signum, _: stop_signals.record(signum))
    try:
        graph.start(record, record_topics, foxglove_port, stop=interrupted)
        if foxglove_port is not None and not interrupted():
            print(f"monopod launch: Foxglove: open ws://127.0.0.1:{foxglove_port}",
                  flush=True)
        if not interrupted():
            problem = supervisor.Supervisor(graph, files.heartbeat_dir).watch(stop=interrupted)
        if interrupted():
            print(f"monopod launch: interrupted ({stop_signals.name()}), "
                  f"stopping the graph", file=sys.stderr, flush=True)
        elif problem is not None:
            print(f"monopod launch: {problem}; stopping the graph", file=sys.stderr,
                  flush=True)
    finally:
        codes = graph.stop()
        if main_thread:
            for sig, handler in previous.items():
                if handler is not None:          # None: a handler not set from Python
                    signal.signal(sig, handler)
    graph.outcome = (supervisor.interrupted(codes) if interrupted()
                     else conclude(graph, problem, codes, record))
    return graph, codes
