"""Supervision of the node graph that ``monopod launch`` runs, and its exit codes.

Every node is watched, not only the simulator: a node that dies (any exit before the
simulator's end), stops (SIGSTOP: process state ``T``) or hangs (its heartbeat file,
``$MONOPOD_HEARTBEAT_DIR/<node>``, touched from its executor every 0.5 s, goes stale) ends the
run at once: one line naming the node, the others stopped cleanly (SIGINT, in order), exit
code :data:`EXIT_NODE_FAILED`. When the simulator ends the run itself its exit code says how
(done, the robot failed, a peer stopped answering), and a recorded bag is checked for every
sensor tick the simulator published (:func:`monopod_bag.completeness.sensor_gaps`).

Exit codes of ``monopod launch`` (also in the README):

===  ======================================================================================
0    done: the scenario ran to its end, every node stopped cleanly, the bag is complete
1    the robot failed (fall, stuck, off terrain, ...): the run itself is the result
2    bad input (scenario, option, parameter), refused before anything started
3    a node failed: died, hung, or stopped answering (named on the line)
4    the bag is incomplete: sensor ticks missing (named per topic)
5    the disk filled: the recorder stopped (path and free space on the line) and closed the
     bag with every chunk written before, in the room it had reserved for that
130  interrupted (Ctrl-C / SIGINT, SIGTERM to ``monopod launch``): the graph was stopped
     (the line says whether every node stopped cleanly, else names those that did not)
===  ======================================================================================

A node stopped by a signal sent to *it* (not to launch) before the scenario's end is a node
failure (3): the simulator says so in its status file (``interrupted``), any other node by
exiting while the run goes on.

When several apply, the first in this order wins: interrupted, disk full, node failure, bag
incomplete, robot failure. A node that never writes its first heartbeat (hung while it was
built) counts as hung :data:`STARTUP_TIMEOUT_S` after the graph started.
"""
from __future__ import annotations

import json
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from monopod_msgs_py import files

if TYPE_CHECKING:
    from monopod_bringup.launch import Graph

EXIT_DONE, EXIT_ROBOT_FAILED, EXIT_BAD_INPUT = 0, 1, 2
EXIT_NODE_FAILED, EXIT_BAG_INCOMPLETE, EXIT_INTERRUPTED = 3, 4, 130
EXIT_DISK_FULL = files.EXIT_DISK_FULL
# What the simulator's own exit codes mean (monopod_sim.node).
SIM_EXIT_RUN_FAILED, SIM_EXIT_PEER_LOST = 1, 3

NODE_NAMES = {"simulator": "monopod_sim", "controller": "monopod_control",
              "recorder": "monopod_recorder", "viz": "monopod_viz",
              "foxglove": "monopod_foxglove"}
"""ROS node name of each process role (the heartbeat file's name)."""
POLL_S = 0.1
HANG_TIMEOUT_S = 10.0
"""A heartbeat older than this is a hung node. Long, because a node beats only from its
executor, and a simulator legitimately spends up to ``lockstep_timeout_s`` (2 s) in one wait
and a loaded machine stalls processes for a second or more."""
STARTUP_TIMEOUT_S = 240.0
"""A node whose first heartbeat has not come this long after its start never came up (hung
while it was built). Above what start-up legitimately takes: the viz node waits up to 60 s
for the recorder on ``/tf`` before it beats, and the simulator and the controller compile
their kernels while they are built: on a cold numba cache (a fresh clone) that took 90 s of
CPU, 133 s wall on a loaded 2-core machine (2026-12-17); seconds once cached."""


@dataclass(frozen=True)
class Outcome:
    """How a graph run ended: the exit code and one line saying why."""

    code: int
    message: str


def describe_exit(code: int | None) -> str:
    """``killed by SIGKILL``, ``exit code 1``, ``still running``."""
    if code is None:
        return "still running"
    if code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def _stopped(pid: int) -> bool:
    """Whether process ``pid`` is stopped (SIGSTOP, a debugger): state T or t."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] in ("T", "t")


class Supervisor:
    """Watches the processes of a started :class:`~monopod_bringup.launch.Graph`.

    Parameters
    ----------
    graph : Graph
        The running graph (its ``processes`` by role).
    heartbeat_dir : path or None
        Where the nodes touch their heartbeat files (None: no hang detection).
    hang_timeout_s : float
        Heartbeat age that counts as a hang.
    """

    def __init__(self, graph: "Graph", heartbeat_dir: Path | None,
                 hang_timeout_s: float = HANG_TIMEOUT_S,
                 startup_timeout_s: float = STARTUP_TIMEOUT_S) -> None:
        self.graph = graph
        self.heartbeat_dir = heartbeat_dir
        self.hang_timeout_s = hang_timeout_s
        self.startup_timeout_s = startup_timeout_s
        self._started = time.time()

    def _problem(self, role: str) -> str | None:
        """Why the node in ``role`` is failing (died, stopped, hung), or None."""
        proc = self.graph.processes[role]
        name = self.graph.names.get(role, NODE_NAMES[role])
        code = proc.poll()
        if code is not None:
            return f"{name} ({role}) died: {describe_exit(code)}"
        if _stopped(proc.pid):
            return f"{name} ({role}) is stopped (SIGSTOP): not running"
        if self.heartbeat_dir is not None:
            beat = self.heartbeat_dir / name
            try:
                age = time.time() - beat.stat().st_mtime
            except OSError:                # not up yet, within the start-up deadline
                waited = time.time() - self._started
                if waited > self.startup_timeout_s:
                    return f"{name} ({role}) hung: no heartbeat {waited:.0f} s after its start"
                return None
            if age > self.hang_timeout_s:
                return f"{name} ({role}) hung: no heartbeat for {age:.0f} s"
        return None

    def watch(self, timeout_s: float | None = None,
              stop: Callable[[], bool] = lambda: False) -> str | None:
        """Wait until the simulator exits or ``stop()`` (None) or another node fails (its
        one-line problem).

        Raises ``subprocess.TimeoutExpired``-like ``TimeoutError`` after ``timeout_s``.
        """
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        sim = self.graph.processes["simulator"]
        while True:
            if sim.poll() is not None or stop():
                return None
            for role in self.graph.processes:
                problem = self._problem(role)
                if problem is not None:
                    if role == "simulator" and sim.poll() is not None:
                        return None
                    return problem
            if deadline is not None and time.monotonic() > deadline:
                raise TimeoutError(f"graph still running after {timeout_s:g} s")
            time.sleep(POLL_S)


def sim_status(path: Path) -> dict:
    """The simulator's status file (empty if it wrote none: killed, or bad input)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def interrupted(codes: dict[str, int]) -> Outcome:
    """The outcome of a run stopped by a signal to launch: exit code 130, and whether every
    node stopped cleanly (exit code 0) or which did not."""
    unclean = [f"{NODE_NAMES[role]} ({role}) {describe_exit(code)}"
               for role, code in codes.items() if code != 0]
    if not unclean:
        return Outcome(EXIT_INTERRUPTED, "interrupted: the graph was stopped cleanly")
    return Outcome(EXIT_INTERRUPTED, f"interrupted: the graph was stopped; not cleanly: "
                                     f"{', '.join(unclean)}")


def conclude(problem: str | None, codes: dict[str, int], status: dict,
             bag_gaps: dict[str, int] | None, bag: Path | None = None) -> Outcome:
    """The outcome of a run from what the supervisor saw and how each node exited.

    Parameters
    ----------
    problem : str or None
        A node failure seen while the run went on (:meth:`Supervisor.watch`).
    codes : dict
        Exit code of each role after the graph was stopped.
    status : dict
        The simulator's status file (:func:`sim_status`).
    bag_gaps : dict or None
        Sensor ticks missing per topic (None: nothing recorded).
    bag : Path, optional
        The bag directory (named when the disk filled).
    """
    if codes.get("recorder") == EXIT_DISK_FULL:
        where = files.disk_full_message(bag) if bag is not None else "disk full"
        return Outcome(EXIT_DISK_FULL, f"{where}: the recorder stopped and closed the bag "
                                       f"with every chunk written before; stopped the others")
    if problem is not None:
        return Outcome(EXIT_NODE_FAILED, f"node failure: {problem}; stopped the others")
    sim = codes.get("simulator")
    run_status = status.get("status", "")
    if sim == SIM_EXIT_PEER_LOST:
        peer = {"controller_lost": "monopod_control (controller)",
                "recorder_lost": "monopod_recorder (recorder)"}.get(run_status, "a peer")
        return Outcome(EXIT_NODE_FAILED, f"node failure: {peer} stopped answering; the "
                                         f"simulator held the safe command and ended the run"
                                         f"{_at(status)}")
    if run_status == "interrupted":
        # Launch stops the simulator only after the run (interrupted runs are concluded by
        # interrupted()): someone else's signal ended it early.
        who = status.get("node", NODE_NAMES["simulator"])
        return Outcome(EXIT_NODE_FAILED, f"node failure: {who} (simulator) was stopped "
                                         f"by a signal before the scenario's end"
                                         f"{_at(status)}; stopped the others")
    # Without its status file the simulator did not end the run itself: it crashed (an
    # uncaught exception is exit code 1 too) or was killed.
    if sim not in (0, SIM_EXIT_RUN_FAILED) or not status:
        verb = "died" if sim is None or sim < 0 or not status else "failed"
        return Outcome(EXIT_NODE_FAILED, f"node failure: monopod_sim (simulator) {verb}: "
                                         f"{describe_exit(sim)}; stopped the others")
    for role, code in codes.items():
        if role != "simulator" and code != 0:
            return Outcome(EXIT_NODE_FAILED, f"node failure: {NODE_NAMES[role]} ({role}) "
                                             f"{describe_exit(code)} when stopped")
    if bag_gaps:
        lost = ", ".join(f"{topic} {n}" for topic, n in sorted(bag_gaps.items()))
        return Outcome(EXIT_BAG_INCOMPLETE, f"bag incomplete: sensor ticks missing: {lost}")
    if sim == SIM_EXIT_RUN_FAILED:
        return Outcome(EXIT_ROBOT_FAILED, f"robot failure: the run ended by "
                                          f"{run_status or 'a failure'}{_at(status)}")
    return Outcome(EXIT_DONE, f"done: {run_status or 'finished'}{_at(status)}"
                              + (", bag complete" if bag_gaps is not None else ""))


def _at(status: dict) -> str:
    return f" at t={status['t_s']:.3f} s" if "t_s" in status else ""
