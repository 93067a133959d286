"""Simulator node: the plant, its sensors and its embedded motor driver on the ROS graph.

Per sensor tick it publishes the three sensor topics (one shared stamp) and ``/clock``;
decimated, the ground truth (``/monopod/ground_truth``, ``/monopod/ground_truth/terrain``);
the soil truth (:mod:`monopod_sim.soil_truth`): the terrain once (``/monopod/sim/terrain``)
and the footprints left in it whenever one appears or deepens (``/monopod/sim/footprints``),
checked at ``marker_rate_hz``. It draws nothing: ``monopod_viz`` makes the markers. The
embedded driver is the plant's own, the contract's driver law (:mod:`monopod_msgs_py.driver`:
PD servo in flight, constant torque in stance); the node only sets its command when a stride
command arrives.

Modes (docs/architecture.md):

* ``lockstep`` -- at every decision tick (t0 for stride 1, then each liftoff tick) the node
  waits for the controller's command stamped with that tick before simulating on; in between it
  runs as fast as the graph allows. Results equal the headless runner's.
* ``realtime`` -- paced by the wall clock at the tick rate; commands apply when they arrive.

If commands stop coming (realtime: none ``command_timeout_s`` of sim time after a decision
tick; lockstep: none within ``lockstep_timeout_s`` of wall time) the driver holds the safe
command -- leg to neutral (gamma_td = 0), zero stance torque -- and the node warns.

Run: ``python -m monopod_sim.node --ros-args -p scenario:=fig4-mars-rough -p mode:=realtime``
(console script ``monopod_sim``). Any scenario value can be overridden by its dotted key,
e.g. ``-p robot.body_mass_kg:=4.2``; bad values end the node at start with exit code 2.
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import gc
import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from monopod_msgs_py import convert, sensor_registry, stop_signals, topics
from monopod_msgs_py.diagnostics import Level, RateMeter, RunClock, Status
from monopod_msgs_py.driver import SAFE_COMMAND, SAFE_STRIDE, DriverLoop
from monopod_msgs_py.node_main import EXIT_OK, LoopBeat, run_node, running, spin_until
from monopod_msgs_py.node_params import ParamError, declare, declare_raw, refuse_unknown
from monopod_msgs_py.point_cloud import to_cloud
from monopod_sim import engine, realtime, scenario as scenario_mod, soil_truth
from monopod_sim.realtime import GC_EVERY_TICKS
from monopod_sim.plant import Plant, Segment
from monopod_sim.scenario import Scenario, ScenarioError

MODES = ("lockstep", "realtime")
# Scenario keys that are not physics: the controller's sections go to the controller node.
NOT_OVERRIDABLE = ("name", "description", "controller", "commands")
# Lockstep publishes at most this many ticks between two looks at incoming messages.
LOCKSTEP_CHUNK_TICKS = 20
# At the end of a run the simulator waits this long for its readers' acks: a recorder or viz
# node starved of CPU can be seconds behind, and what the exiting writer still holds would be
# lost (acks come at once when nobody lags).
ACK_TIMEOUT_S = 5.0
SOIL_WRITER_DEPTH = 1     # latched, the newest set is all a reader needs
TR = engine.TRUTH_COL
EXIT_RUN_FAILED = 1
EXIT_PEER_LOST = 3
"""Exit code: a peer stopped answering (lockstep: no command, or a recorder that does not
keep up within ``lockstep_timeout_s``); the run was ended holding the safe command."""
PEER_LOST = ("controller_lost", "recorder_lost")


def _leaves(data: dict, prefix: str = "") -> dict[str, Any]:
    """Dotted-key leaves of a nested mapping."""
    out = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_leaves(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _nest(leaves: dict[str, Any]) -> dict:
    out: dict = {}
    for key, value in leaves.items():
        *parents, last = key.split(".")
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return out


class SimulatorNode(Node):
    """Steps :class:`monopod_sim.plant.Plant` and plays the robot's driver on the graph.

    Parameters (ROS)
    ----------------
    scenario : str
        Scenario preset name or YAML path.
    <section>.<key>, duration_s, seed, gravity : any
        Override of one scenario value (``robot.body_mass_kg``, ``terrain.soil``, ...).
    mode : str
        ``lockstep`` or ``realtime``.
    command_timeout_s : float
        Realtime: sim time after a decision tick without a command before the safe command.
    lockstep_timeout_s : float
        Lockstep: wall time to wait for a decision tick's command before the safe command.
    startup_timeout_s : float
        Wall time to wait at start for the subscribers and the stride-1 command.
    wait_for_subscribers : int
        Matched subscriptions each sensor topic needs before the first tick (the controller,
        plus the recorder when recording), since sensor topics are volatile.
    max_lead_ticks : int
        Lockstep flow control: how far the simulator may run ahead of the controller's
        latest ``/monopod/state_estimate`` stamp (must exceed the estimate's tick spacing).
    max_recorder_lead_ticks : int
        Lockstep flow control: how far it may run ahead of the recorder's progress
        (``/monopod/recorder/progress``); below the sensor writers' history, so no tick is
        overwritten before the recorder has it.
    realtime_priority : int
        Realtime mode: SCHED_FIFO priority of the process where permitted, logged at start
        (0: normal scheduling); see :mod:`monopod_sim.realtime`.
    status_file : str
        If set, a JSON file written at the end: status, ticks published, last stamp (what
        ``monopod launch`` checks the bag against).
    truth_rate_hz, marker_rate_hz : float
        Publishing rates in sim time (decimated ticks) of the ground truth, and of the check
        for changed footprints (``/monopod/sim/footprints``).
    executor : str
        ``events`` (default) or ``single_threaded``; read by :func:`main`.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("monopod_sim", **kwargs)
        p = self._declare
        source = p("scenario", "fig4-mars-rough", "scenario preset name or YAML file")
        self.mode = p("mode", "lockstep", "lockstep or realtime")
        self.command_timeout_s = p("command_timeout_s", 0.05,
                                   "realtime: sim time without a command after a decision "
                                   "tick before holding the safe command [s]")
        self.lockstep_timeout_s = p("lockstep_timeout_s", 2.0,
                                    "lockstep: wall time to wait for a command [s]")
        self.startup_timeout_s = p("startup_timeout_s", 60.0,
                                   "wall time to wait for subscribers and stride 1 [s]")
        self.wait_for_subscribers = p("wait_for_subscribers", 1,
                                      "matched subscriptions per sensor topic before t0")
        self.max_lead_ticks = p("max_lead_ticks", 60,
                                "lockstep: ticks the simulator may run ahead of the "
                                "controller's latest state estimate")
        self.max_recorder_lead_ticks = p(
            "max_recorder_lead_ticks", topics.SENSOR_WRITER_DEPTH // 2,
            "lockstep: ticks the simulator may run ahead of the recorder's progress")
        self.status_file = p("status_file", "", "JSON status written at the end ('' = none)")
        self.realtime_priority = p("realtime_priority", realtime.DEFAULT_PRIORITY,
                                   "realtime mode: SCHED_FIFO priority where permitted "
                                   "(0 = normal scheduling)")
        truth_rate = p("truth_rate_hz", topics.TRUTH_RATE_HZ, "ground truth rate [Hz, sim]")
        marker_rate = p("marker_rate_hz", topics.MARKER_RATE_HZ,
                        "footprint check rate [Hz, sim]")
        p("executor", "events", "executor: events or single_threaded")
        for name, value, rule in (
                ("mode", self.mode, self.mode in MODES),
                ("command_timeout_s", self.command_timeout_s, self.command_timeout_s > 0),
                ("lockstep_timeout_s", self.lockstep_timeout_s, self.lockstep_timeout_s > 0),
                ("startup_timeout_s", self.startup_timeout_s, self.startup_timeout_s > 0),
                ("wait_for_subscribers", self.wait_for_subscribers,
                 self.wait_for_subscribers >= 0),
                ("max_lead_ticks", self.max_lead_ticks, self.max_lead_ticks > 0),
                ("realtime_priority", self.realtime_priority, 0 <= self.realtime_priority <= 99),
                ("max_recorder_lead_ticks", self.max_recorder_lead_ticks,
                 0 < self.max_recorder_lead_ticks < topics.SENSOR_WRITER_DEPTH),
                ("truth_rate_hz", truth_rate, truth_rate > 0),
                ("marker_rate_hz", marker_rate, marker_rate > 0)):
            if not rule:
                raise ScenarioError(f"parameter {name}: invalid value {value!r}"
                                    + (f" (one of {', '.join(MODES)})" if name == "mode" else ""))
        self.scenario = sc = self._load_scenario(source)
        self.plant = Plant(sc.plant_params(), sc.build_terrain(), sc.initial, seed=sc.seed)
        self.rate_hz = sc.sensors.rate_hz
        self.n_ticks = int(round(sc.duration_s * self.rate_hz)) + 1   # as the headless runner
        self._truth_every = max(1, round(self.rate_hz / truth_rate))
        self._marker_every = max(1, round(self.rate_hz / marker_rate))
        self._footprints_version: tuple[float, float] | None = None
        noise = sc.sensors
        imu_cov = convert.ImuCovariance(
            accel_variance=(noise.accel_std_mps2 ** 2, 0.0, noise.accel_std_mps2 ** 2),
            gyro_variance=(0.0, noise.gyro_std_radps ** 2, 0.0))
        # Serialized sensor messages of the registry's fixed layouts (no message objects).
        self._encoder = sensor_registry.TickEncoder({"imu": imu_cov.layout_constants()})

        # Lockstep flow control keeps the simulator close to the controller, not to a
        # recorder: the deeper writer history covers a recorder that falls behind.
        self._pubs = [self.create_publisher(
            s.topic.msg_class(), s.topic.name,
            dataclasses.replace(s.topic.qos, depth=topics.SENSOR_WRITER_DEPTH).profile())
            for s in sensor_registry.SENSORS]
        # Reliable with a deep history, so that a recorder gets every tick (docs/bags.md).
        self._clock_pub = self.create_publisher(Clock, topics.CLOCK.name, dataclasses.replace(
            topics.CLOCK.qos, depth=topics.SENSOR_WRITER_DEPTH).profile())
        self._truth_pub = self.create_publisher(Odometry, topics.GROUND_TRUTH.name, dataclasses.replace(
            topics.GROUND_TRUTH.qos, depth=topics.DIAGNOSTIC_WRITER_DEPTH).profile())
        self._terrain_pub = self.create_publisher(
            Vector3Stamped, topics.GROUND_TRUTH_TERRAIN.name, dataclasses.replace(
                topics.GROUND_TRUTH_TERRAIN.qos, depth=topics.DIAGNOSTIC_WRITER_DEPTH).profile())
        self._terrain_cloud_pub = self.create_publisher(
            PointCloud2, topics.SIM_TERRAIN.name, topics.SIM_TERRAIN.qos.profile())
        self._terrain_cloud_pub.publish(to_cloud(0, topics.FRAME_ODOM, soil_truth.terrain_columns(
            self.plant.terrain)))
        self._footprints_pub = self.create_publisher(
            PointCloud2, topics.SIM_FOOTPRINTS.name, dataclasses.replace(
                topics.SIM_FOOTPRINTS.qos, depth=SOIL_WRITER_DEPTH).profile())
        self._command_sub = self.create_subscription(
            topics.STRIDE_COMMAND.msg_class(), topics.STRIDE_COMMAND.name, self._on_command,
            topics.STRIDE_COMMAND.qos.profile())
        self.create_subscription(Odometry, topics.STATE_ESTIMATE.name, self._on_estimate,
                                 topics.STATE_ESTIMATE.qos.profile())
        self.create_subscription(Time, topics.RECORDER_PROGRESS.name, self._on_recorder,
                                 topics.RECORDER_PROGRESS.qos.profile())
        self._controller_ns = -1       # stamp of the controller's latest state estimate
        self._recorder_ns = -1         # stamp every sensor topic is recorded up to
        # The contract's driver law for the commands (matching, decision ticks, timeout, safe
        # hold); the engine runs the contact rule and the servo of the same law compiled.
        self.law = DriverLoop(sc.driver, sc.contact_thresholds, sc.robot.torque_limit_Nm,
                              self.command_timeout_s)
        # Stamps of the commands received (lockstep waits for its decision tick's).
        self._answered: set[int] = set()
        self._started = False          # stride 1 is in force (the run began)
        self.late_ticks = 0            # realtime: ticks published more than a period late
        self._ticks_published = 0
        self._last_published_ns = -1
        self.safe_holds = 0
        self.commands_received = 0
        self._rate = RateMeter(time.monotonic())
        self.get_logger().info(sc.robot_section.describe())
        self.run_clock = RunClock(origin_ns=0)     # sim time: the run starts at 0
        # Load the compiled kernels now, while the node is built (a realtime run must not
        # stall in its first tick): compiling them with a cold cache takes longer than the
        # supervisor's 10 s between heartbeats, which start once the node is built; before
        # its first heartbeat a node is given the start-up deadline.
        Plant(self.plant.params, self.plant.terrain.copy(), sc.initial).advance(1)

    # --- set-up ------------------------------------------------------------------------
    def _declare(self, name: str, default: Any, description: str) -> Any:
        try:
            return declare(self, name, default, description, type(default))
        except ParamError as exc:
            raise ScenarioError(str(exc)) from None

    def _load_scenario(self, source: str) -> Scenario:
        """The scenario with every ``<section>.<key>`` parameter override applied."""
        base = scenario_mod.load(source)
        data = base.to_dict()
        fixed = {k: data.pop(k) for k in NOT_OVERRIDABLE}
        leaves = {}
        for key, default in _leaves(data).items():
            # Dynamic typing: a wrong type becomes a ScenarioError naming the key, not an
            # rclpy type exception.
            leaves[key] = declare_raw(self, key, default, f"scenario value {key}",
                                      read_only=True)
        refuse_unknown(self, "scenario keys are <section>.<key>, e.g. robot.body_mass_kg")
        return scenario_mod.from_dict({**fixed, **_nest(leaves)})

    def _on_command(self, msg: Any) -> None:
        try:
            cmd = convert.msg_to_command(msg)
        except ValueError as exc:
            self.get_logger().error(f"ignoring malformed stride command: {exc}")
            return
        ns = convert.time_to_ns(msg.header.stamp)
        self.commands_received += 1
        was_safe = self.law.selector.safe
        applied = self.law.on_command(cmd.stride, ns, cmd.touchdown_angle, cmd.stance_torque,
                                      round(self.plant.t * 1e9))
        if cmd.stride == SAFE_STRIDE:       # the controller gave up (contract v2)
            self._hold_safe("safe command from the controller")
            return
        if self.mode == "lockstep":
            self._answered.add(ns)
        # Realtime: a command applies as it arrives (from the next tick); lockstep applies
        # its decision tick's command at that tick (run()).
        if self.mode == "realtime" and applied:
            self.plant.set_command(*self.law.selector.command)
            if was_safe and self._started:
                self.get_logger().info(f"stride commands resumed (stride {cmd.stride}) at "
                                       f"t={self.plant.t:.3f} s")

    def _on_estimate(self, msg: Odometry) -> None:
        self._controller_ns = max(self._controller_ns, convert.time_to_ns(msg.header.stamp))

    def _on_recorder(self, msg: Time) -> None:
        self._recorder_ns = max(self._recorder_ns, convert.time_to_ns(msg))

    def _hold_safe(self, why: str) -> None:
        self.law.selector.hold_safe()
        self.plant.set_command(*SAFE_COMMAND)
        self.safe_holds += 1
        self.get_logger().warning(f"{why}; holding the safe command (gamma_td=0, tau_s=0) "
                                  f"from t={self.plant.t:.3f} s")

    def _start(self, executor: Executor) -> None:
        """Wait for the subscribers and the stride-1 command, then set it."""
        if not spin_until(executor, lambda: min(
                p.get_subscription_count() for p in self._pubs) >= self.wait_for_subscribers,
                self.startup_timeout_s) and running():
            self.get_logger().warning(f"starting with fewer than {self.wait_for_subscribers} "
                                      f"subscribers on the sensor topics")
        if spin_until(executor, lambda: self.law.selector.stride is not None,
                      self.startup_timeout_s):
            self.plant.set_command(*self.law.selector.command)
            self._started = True
        elif running():
            self._hold_safe(f"no stride-1 command within {self.startup_timeout_s:g} s of start")

    def diagnostics(self) -> list[Status]:
        """This node's health (``/diagnostics`` at 1 Hz, :func:`node_main.attach_diagnostics`)."""
        rate = self._rate.read(time.monotonic())
        name = self.get_name()
        statuses = [
            Status(f"{name}: sensors", Level.OK if rate > 0 else Level.STALE,
                   f"{rate:.0f} ticks/s ({self.mode})",
                   {"rate_hz": rate, "nominal_rate_hz": self.rate_hz, "sim_time_s": self.plant.t,
                    "ticks": self.plant.tick + 1, "ticks_late": self.late_ticks}),
            Status(f"{name}: commands", Level.WARN if self.law.selector.safe else Level.OK,
                   "holding the safe command" if self.law.selector.safe else "in force",
                   {"received": self.commands_received, "late": self.law.late_commands,
                    "safe_holds": self.safe_holds, "liftoffs": self.plant.stride})]
        return statuses

    # --- publishing --------------------------------------------------------------------
    def _publish(self, seg: Segment, first_tick: int) -> None:
        """Sensor messages and /clock of every tick of ``seg``; truth and footprints decimated."""
        robot = self.scenario.robot
        tr = seg.truth
        # The sensor's effort entries: the torque the driver held over the interval ending at
        # the tick (causal, what a current sensor reads) and the leg spring force.
        length = np.hypot(tr[:, TR["x_ft"]] - tr[:, TR["x"]], tr[:, TR["y_ft"]] - tr[:, TR["y"]])
        spring = robot.leg_stiffness_N_per_m * (robot.leg_rest_length_m - length)
        tau = tr[:, TR["tau"]]
        self._rate.add(len(seg.sensors))
        if len(seg.sensors):
            self._ticks_published += len(seg.sensors)
            self._last_published_ns = convert.seconds_to_ns(float(seg.sensors[-1, 0]))
            self.run_clock.observe(self._last_published_ns)
        encode, pubs, clock = self._encoder.encode, self._pubs, self._clock_pub.publish
        for i, (row, extras) in enumerate(zip(seg.sensors.tolist(),
                                              zip(tau.tolist(), spring.tolist()))):
            t = row[0]
            ns = convert.seconds_to_ns(t)
            for pub, data in zip(pubs, encode(row, extras, ns)):
                pub.publish(data)
            clock(sensor_registry.time_bytes(ns))
            tick = first_tick + i
            if tick % self._truth_every == 0:
                x, y, vx, vy = (float(tr[i, TR[k]]) for k in ("x", "y", "vx", "vy"))
                self._truth_pub.publish(convert.body_state_to_odometry(t, x, y, vx, vy))
                self._terrain_pub.publish(convert.terrain_to_msg(t, float(tr[i, TR["slope"]])))
            if tick % self._marker_every == 0:
                self._publish_footprints(t)

    def _publish_footprints(self, t: float) -> None:
        """The touched cells, when a footprint appeared or deepened since the last message
        (the memory of the segment's end: up to one lockstep chunk early)."""
        memory = self.plant.terrain.memory
        version = soil_truth.memory_version(memory)
        if version == self._footprints_version:
            return
        self._footprints_version = version
        self._footprints_pub.publish(to_cloud(convert.seconds_to_ns(t), topics.FRAME_ODOM,
                                              soil_truth.footprint_columns(self.plant.terrain)))

    # --- the run -----------------------------------------------------------------------
    def run(self, executor: Executor) -> int:
        """Simulate the whole scenario; exit code (0 done, 1 the robot failed)."""
        self._start(executor)
        wall0 = time.monotonic()
        self.get_logger().info(f"running {self.scenario.name} in {self.mode} mode for "
                               f"{self.scenario.duration_s:g} s")
        status = (self._run_lockstep if self.mode == "lockstep" else self._run_realtime)(executor)
        wall = time.monotonic() - wall0
        ack_deadline = time.monotonic() + ACK_TIMEOUT_S    # one bound for every topic
        # every reliable topic, so that a recorder behind the graph gets the run's last ticks
        for pub in (*self._pubs, self._clock_pub, self._truth_pub, self._terrain_pub,
                    self._footprints_pub):
            pub.wait_for_all_acked(Duration(seconds=max(0.0, ack_deadline - time.monotonic())))
        # Also on a stop: the recorder gets every tick published (a bag of whole ticks);
        # not when launch died: the recorder is stopping with us and records nothing more.
        if status != "recorder_lost" and self._recording() and not stop_signals.orphaned():
            last_ns = self._last_published_ns
            if not spin_until(executor, lambda: self._recorder_ns >= last_ns,
                              ACK_TIMEOUT_S, when_stopping=True):
                self.get_logger().error(f"the recorder has not recorded up to the last tick "
                                        f"t={last_ns / 1e9:.3f} s: the bag may be incomplete")
        self._write_status(status)
        t_end = self.plant.t
        summary = (f"t={t_end:.3f} s after {wall:.2f} s wall ({t_end / max(wall, 1e-9):.2f}x "
                   f"real time), {self.plant.stride} liftoffs, {self.safe_holds} safe holds")
        if self.mode == "realtime":
            summary += f", {self.late_ticks} of {self.plant.tick + 1} ticks late"
        if status in ("done", "decision"):
            self.get_logger().info(f"finished: {summary}")
            return EXIT_OK
        if status == "interrupted":
            self.get_logger().info(f"interrupted: {summary}")
            return EXIT_OK
        if status in PEER_LOST:
            self.get_logger().error(f"run ended by {status} at t={t_end:.3f} s: {summary}")
            return EXIT_PEER_LOST
        self.get_logger().error(f"run ended by {status} at t={t_end:.3f} s "
                                f"(x={self.plant.body.x:.3f} m): {summary}")
        return EXIT_RUN_FAILED

    def _recording(self) -> bool:
        return self.count_publishers(topics.RECORDER_PROGRESS.name) > 0

    def _lagging(self, tick: int) -> str | None:
        """Which peer tick ``tick`` would outrun ("controller", "recorder"), else None."""
        period_ns = 1e9 / self.rate_hz
        if (tick * period_ns - self._controller_ns > self.max_lead_ticks * period_ns
                and self.count_publishers(topics.STATE_ESTIMATE.name)):
            return "controller"
        # The recorder's first progress comes after its first PROGRESS_EVERY_TICKS ticks.
        if (tick * period_ns - max(self._recorder_ns, 0)
                > self.max_recorder_lead_ticks * period_ns and self._recording()):
            return "recorder"
        return None

    def _write_status(self, status: str) -> None:
        if not self.status_file:
            return
        import json

        from monopod_msgs_py import files
        try:
            with files.atomic_write(self.status_file) as f:      # complete or absent
                json.dump({"status": status, "ticks": self._ticks_published,
                           "last_stamp_ns": self._last_published_ns, "t_s": self.plant.t,
                           "safe_holds": self.safe_holds, "late_ticks": self.late_ticks}, f)
        except OSError as exc:
            if not files.is_disk_full(exc):
                raise
            self.get_logger().error(f"{files.disk_full_message(self.status_file)}: no status "
                                    f"file written")

    def _run_lockstep(self, executor: Executor) -> str:
        done, status = 0, "done"
        while done < self.n_ticks:
            if not running():
                return "interrupted"
            # Flow control: a receiver starved of CPU loses what falls out of the writers'
            # history, so the lead over the controller (its state estimate stamps show its
            # progress) and over the recorder (its progress topic) stays below it.
            if not spin_until(executor, lambda: self._lagging(done) is None,
                              self.lockstep_timeout_s):
                if not running():
                    return "interrupted"
                peer = self._lagging(done)
                limit = self.max_lead_ticks if peer == "controller" \
                    else self.max_recorder_lead_ticks
                self._hold_safe(f"{peer} more than {limit} ticks behind (at t={max(self._controller_ns if peer == 'controller' else self._recorder_ns, 0) / 1e9:.3f} s) for "
                                f"{self.lockstep_timeout_s:g} s at t={self.plant.t:.3f} s; "
                                f"ending the run")
                return f"{peer}_lost"
            seg = self.plant.advance(min(self.n_ticks - done, LOCKSTEP_CHUNK_TICKS))
            self._publish(seg, done)
            done += seg.sensors.shape[0]
            status = seg.status
            executor.spin_once(timeout_sec=0)
            if status == "decision":
                ns = convert.seconds_to_ns(float(seg.sensors[-1, 0]))
                self.law.decision(ns)
                if spin_until(executor, lambda: ns in self._answered,
                              self.lockstep_timeout_s):
                    self._answered.discard(ns)
                    self.plant.set_command(*self.law.selector.command)
                elif not running():
                    return "interrupted"
                else:
                    # One timeout, not one per stride: a controller that misses a decision
                    # in lockstep is gone (or hung), and the run's results would be void.
                    self._hold_safe(f"no stride command for the decision tick "
                                    f"t={ns / 1e9:.3f} s within {self.lockstep_timeout_s:g} s; "
                                    f"ending the run")
                    return "controller_lost"
            elif status != "done":
                return status
        return status

    def _run_realtime(self, executor: Executor) -> str:
        period_ns = round(1e9 / self.rate_hz)
        self.get_logger().info(f"realtime pacing: {realtime.set_realtime_priority(self.realtime_priority)}")
        with realtime.no_full_collections():
            return self._realtime_ticks(executor, period_ns)

    def _realtime_ticks(self, executor: Executor, period_ns: int) -> str:
        start = time.monotonic_ns()
        beat = LoopBeat(self)
        for tick in range(self.n_ticks):
            beat(time.monotonic_ns())
            if tick % GC_EVERY_TICKS == 0:
                gc.collect(0)
            due = start + tick * period_ns
            # Sleep in the executor until the tick is due (timers, estimates, recorder
            # progress; now and then when behind). The commands are taken before every tick:
            # a loop that is behind would otherwise hold them (measured: ~1 s old).
            realtime.wait_in(executor, due, int(tick % realtime.TIMER_SPIN_TICKS == 0))
            if not running():
                return "interrupted"
            if time.monotonic_ns() - due > period_ns:
                self.late_ticks += 1
                time.sleep(realtime.BEHIND_SLEEP_S)
            realtime.take_messages(self._command_sub, self._on_command)
            t_ns = tick * period_ns
            # The contract's timeout, checked before the engine decides this tick's torque
            # (the engine's contact rule marks a decision tick only once it has run it).
            if self.law.expire(t_ns):
                self._hold_safe(f"no stride command within {self.command_timeout_s:g} s of "
                                f"sim time after the decision tick "
                                f"t={self.law.awaiting_ns / 1e9:.3f} s")
            seg = self.plant.advance(1)
            self._publish(seg, tick)
            if seg.status == "decision":
                self.law.decision(t_ns)
            elif seg.status != "done":
                return seg.status
        return "done"


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_sim``: 0 done, 1 the robot failed, 2 bad parameters."""
    # ScenarioError is a ValueError; so is a plant that cannot start (foot in ground).
    return run_node(SimulatorNode, label="monopod_sim", args=sys.argv if args is None else args,
                    body=lambda node, executor: node.run(executor))


if __name__ == "__main__":
    sys.exit(main())
