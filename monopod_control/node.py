"""Controller node: sensor ticks in, one stride command per liftoff out (contract v2).

Subscribes only to the three sensor topics of the contract (never to ground truth or
``/clock``), assembles the three messages of each stamp into one tick row and hands it to a
:class:`~monopod_control.tick_stream.TickStream`, which reads the stamps by the contract's time
base (any origin, jitter, missing and late ticks; a broken time base ends the run with the
safe command) and feeds the controller facade one tick at a time (bit-identical to the
headless runner's batches on the simulator's grid). It publishes the command of each liftoff
tick on ``/monopod/stride_command`` stamped with that tick's stamp, and stride 1's once every
sensor topic has a publisher (the start-up handshake: the driver starts the run when it has
stride 1). ``/diagnostics`` at 1 Hz: sensor rate, late and missing ticks, time base, estimate.

Its whole configuration is ROS parameters (:mod:`monopod_control.params`): ``robot.*`` and
``gravity_mps2`` are required (the checked-in ``share/monopod/config/<body>.yaml`` files hold
complete sets), an unknown parameter is refused, and the configuration is logged at start.

Run: ``python -m monopod_control.node --ros-args --params-file mars.yaml``
(console script ``monopod_control``).
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import hashlib
import json
import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from monopod_control.feasibility import infeasible_targets
from monopod_control.params import CHANGE_KEYS, default_parameters, from_parameters
from monopod_control.soil_map import Footprint, SoilMapper, SoilModel
from monopod_control.tick_stream import Stamped, TickStream
from monopod_msgs_py import convert, sensor_registry, topics
from monopod_msgs_py.diagnostics import Level, RateMeter, RunClock, Status, ThrottledLog
from monopod_msgs_py.point_cloud import to_cloud
from monopod_msgs_py.polled import PolledSubscriptions
from monopod_msgs_py.node_main import run_node
from monopod_msgs_py.node_params import (ParamError, checked, declare_raw,
                                         declare_robot_section, refuse_unknown,
                                         robot_section_from)
from monopod_msgs_py.ranges import Range, RangeError, build
from monopod_msgs_py.rt_sched import set_realtime_priority
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS
from monopod_msgs_py.timebase import TimeBaseLimits

# The controller must not lose a tick (docs/contract.md): a lockstep simulator may publish a
# whole stride (~300 ticks) before it waits for the next command, so the queue holds about a
# second of ticks instead of the contract's 100. Depth is not part of QoS matching.
SENSOR_QUEUE_DEPTH = 1000
STREAM_CHECK_PERIOD_S = 1.0
HANDSHAKE_POLL_S = 0.02
RATE_HZ = Range(0.0, 1e5, lo_open=True, unit="Hz")
TIMEOUT_S = Range(0.0, 3600.0, lo_open=True, unit="s")
PRIORITY = Range(0, 99)
SUBSCRIBERS = Range(0, 64)
# Pending ticks older than the newest accepted one by this many periods can never be used.
PENDING_KEEP_PERIODS = 50


def _warm_up(setup) -> None:
    """Run a throwaway controller over one synthetic hop so that every compiled kernel is
    loaded (or compiled, seconds on a cold cache) before the first real tick arrives."""
    ticks = np.zeros((60, N_SENSOR_FIELDS))
    ticks[:, COL["t"]] = np.arange(60) / setup.sensor_rate_hz
    ticks[:, COL["leg_length"]] = setup.robot.leg_rest_length_m
    stance = slice(10, 40)
    ticks[stance, COL["force_axial"]] = 10.0 * setup.contact_thresholds.touchdown_N
    ticks[stance, COL["leg_length"]] *= 0.98
    ticks[stance, COL["accel_z"]] = 2.0 * setup.gravity_mps2
    controller = setup.build()
    controller.initial_command()
    soil = SoilMapper(SoilModel.of_estimator(setup.robot, setup.gravity_mps2,
                                             setup.controller.estimator), 0.0)
    for row in ticks:
        controller.process(row[np.newaxis, :])
        est = controller.estimate
        soil.push(row, est.x, est.y, est.vx, est.vy, est.in_contact)


def configuration_summary(values: dict[str, Any]) -> str:
    """One line naming what the controller runs with, and a hash of every parameter."""
    digest = hashlib.sha256(json.dumps(values, sort_keys=True, default=str).encode()
                            ).hexdigest()[:12]
    return (f"configuration {digest}: g={values['gravity_mps2']:g} m/s^2, robot M="
            f"{values['robot.body_mass_kg']:g} kg m={values['robot.foot_mass_kg']:g} kg L="
            f"{values['robot.leg_rest_length_m']:g} m k={values['robot.leg_stiffness_N_per_m']:g}"
            f" N/m b={values['robot.leg_damping_Ns_per_m']:g} N s/m tau_max="
            f"{values['robot.torque_limit_Nm']:g} N m, contact {values['thresholds.touchdown_N']:.4g}"
            f"/{values['thresholds.liftoff_N']:.4g} N, {values['controller.algorithm']} speed "
            f"{values['controller.xmp.speed_target_mps']:g} m/s clearance "
            f"{values['controller.xmp.clearance_target_m']:g} m, release at ("
            f"{values['initial.x']:g}, {values['initial.y']:g}) m, "
            f"({values['initial.vx']:g}, {values['initial.vy']:g}) m/s over ground "
            f"{values['controller.initial_ground_height_m']:g} m, ticks at "
            f"{values['sensors.rate_hz']:g} Hz, {len(values.get('target_changes.t_s') or [])} "
            f"target changes")


class ControllerNode(Node):
    """The controller facade on the ROS graph.

    Parameters (ROS)
    ----------------
    robot.*, gravity_mps2
        Required: the robot and the gravity (no defaults; see ``share/monopod/config``).
    sensors.*, thresholds.*
        The robot's sensor model (the estimator's noise) and contact rule; without
        ``thresholds.*`` the rule is derived from robot, g and force noise, as on every node
        (:class:`monopod_msgs_py.robot_section.RobotSection`).
    initial.*, controller.*, target_changes.{t_s,speed_mps,clearance_m}
        The rest of the controller setup (:class:`monopod_control.params.ControllerSetup`),
        read-only; target-change times are run times (from the first tick).
    time_base.max_gap_s, time_base.max_backstep_s : float
        When the time base counts as broken (:class:`~monopod_msgs_py.timebase.TimeBaseLimits`).
    estimate_rate_hz : float
        Publishing rate of ``/monopod/state_estimate`` in tick time (decimated).
    sensor_timeout_s : float
        Wall time without messages on a sensor topic after which the node warns, naming it.
    executor : str
        ``events`` (default) or ``single_threaded``; read by :func:`main`.
    wait_for_command_subscribers : int
        Stride 1 goes out once the command topic has this many subscribers as well (default
        1, the driver; ``monopod launch`` adds its recorder): a transient-local sample is
        not reliably delivered to a reader that matches after it was written (Fast DDS),
        and a bag without stride 1 does not replay.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("monopod_control", **kwargs)
        # Everything is declared first, so that a misspelt key is named as unknown before
        # the key it misspells is reported missing.
        raw = self._declare_setup()
        limits_raw = {f"time_base.{k}": declare_raw(
            self, f"time_base.{k}", v, "time base: " + k + " [s]")
            for k, v in dataclasses.asdict(TimeBaseLimits()).items()}
        estimate_rate = declare_raw(self, "estimate_rate_hz", topics.ESTIMATE_RATE_HZ,
                                    "state estimate publishing rate in tick time [Hz]")
        sensor_timeout = declare_raw(self, "sensor_timeout_s", 2.0,
                                     "warn when a sensor topic is silent this long [s, wall]")
        declare_raw(self, "executor", "events", "executor: events or single_threaded")
        command_subscribers = declare_raw(
            self, "wait_for_command_subscribers", 1,
            "subscribers the command topic needs before stride 1 goes out")
        priority = declare_raw(self, "realtime_priority", 0,
                               "SCHED_FIFO priority where permitted (0 = normal scheduling;"
                               " monopod launch sets it in realtime mode)")
        refuse_unknown(self, "see share/monopod/config/mars.yaml for every parameter")
        robot_section_from(raw)            # a missing robot or g named first
        if raw["initial.t"] != 0.0:
            raise ParamError(f"parameter initial.t: must be 0, got {raw['initial.t']!r} "
                             f"(the release is at run time 0, the first tick's stamp)")
        try:
            self.setup = from_parameters(raw)
            limits = build(TimeBaseLimits, "time_base.", limits_raw)
        except RangeError as exc:
            raise ParamError(f"parameter {exc}") from None
        estimate_rate = checked("estimate_rate_hz", estimate_rate, float, RATE_HZ)
        self.sensor_timeout_s = checked("sensor_timeout_s", sensor_timeout, float, TIMEOUT_S)
        priority = checked("realtime_priority", priority, int, PRIORITY)
        self.wait_for_command_subscribers = checked(
            "wait_for_command_subscribers", command_subscribers, int, SUBSCRIBERS)
        rule = self.setup.contact_thresholds
        values = {**raw, "thresholds.touchdown_N": rule.touchdown_N,
                  "thresholds.liftoff_N": rule.liftoff_N}
        # The same refusal of unreachable targets as a scenario's at load (not a clamp).
        problem = infeasible_targets(self.setup.robot, self.setup.gravity_mps2,
                                     self.setup.controller.xmp,
                                     self.setup.controller.min_foot_clearance_m)
        if problem is not None:
            raise ParamError(f"controller.xmp: {problem}")
        if priority:
            self.get_logger().info(f"scheduling: {set_realtime_priority(priority)}")
        self.get_logger().info(configuration_summary(values))
        self.get_logger().info(self.setup.section.describe())
        self.get_logger().debug("parameters: " + json.dumps(values, default=str))

        _warm_up(self.setup)
        self.stream = TickStream(self.setup, limits)
        self.controller = self.stream.controller
        rate = self.setup.sensor_rate_hz
        self._period_ns = round(1e9 / rate)
        self._estimate_every = max(1, round(rate / estimate_rate))
        # Ticks not yet complete, by stamp [ns]: [row, mask of the sensors received]
        # (bit i = sensor_registry.SENSORS[i]); rows are reused once a tick is done.
        self._pending: dict[int, list] = {}
        self._spare_rows: list[np.ndarray] = []
        self.ticks = 0
        self.incomplete_ticks = 0
        self.malformed_ticks = 0
        self._estimates_sent = 0
        self._started = False

        self._command_pub = self.create_publisher(
            JointState, topics.STRIDE_COMMAND.name, topics.STRIDE_COMMAND.qos.profile())
        # Deeper writer history than the contract's (not part of QoS matching): a recorder or
        # viz node starved of CPU must not lose estimates (topics.DIAGNOSTIC_WRITER_DEPTH).
        self._estimate_pub = self.create_publisher(
            Odometry, topics.STATE_ESTIMATE.name, dataclasses.replace(
                topics.STATE_ESTIMATE.qos, depth=topics.DIAGNOSTIC_WRITER_DEPTH).profile())
        self._prediction_pub = self.create_publisher(
            PointStamped, topics.PREDICTED_TOUCHDOWN.name,
            topics.PREDICTED_TOUCHDOWN.qos.profile())
        # The soil under each footprint, from the same ticks and estimate (soil_map.py).
        self._soil = SoilMapper(SoilModel.of_estimator(
            self.setup.robot, self.setup.gravity_mps2, self.setup.controller.estimator),
            self.setup.controller.min_stance_s)
        self._soil_pub = self.create_publisher(
            topics.SOIL_MAP.msg_class(), topics.SOIL_MAP.name, topics.SOIL_MAP.qos.profile())
        sensor_qos = dataclasses.replace(topics.SENSOR_QOS, depth=SENSOR_QUEUE_DEPTH).profile()
        # Serialized messages, decoded by the registry's fixed layouts (a few us a message
        # instead of rclpy's message objects; another layout is decoded in full), taken once
        # a millisecond by the node's loop instead of a callback a message (polled.py).
        self.polled = PolledSubscriptions(self)
        self._subs = [self.polled.add(sensor.topic.msg_class(), sensor.topic.name,
                                      self._sensor_callback(slot), sensor_qos)
                      for slot, sensor in enumerate(sensor_registry.SENSORS)]
        self._seen = [0] * len(topics.SENSOR_TOPICS)
        self._last_seen = [time.monotonic()] * len(topics.SENSOR_TOPICS)
        self._silent: frozenset[str] = frozenset()
        self._rate = RateMeter(time.monotonic())
        self.run_clock = RunClock()     # the driver's clock, from its first tick
        self._drop_log = ThrottledLog(self.get_logger().warning)   # incomplete ticks
        self._reported_fault = False
        # Wall clock on purpose: these must fire even when no sim time flows.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(STREAM_CHECK_PERIOD_S, self._check_streams, clock=steady)
        self._handshake = self.create_timer(HANDSHAKE_POLL_S, self._try_start, clock=steady)
        self.get_logger().info(
            f"controller {self.setup.controller.algorithm} ready (contract "
            f"{topics.CONTRACT_VERSION}): speed target {self.controller.targets.speed_mps} "
            f"m/s, clearance {self.controller.targets.clearance_m} m, ticks at {rate:g} Hz; "
            f"stride 1 goes out once every sensor topic has a publisher and the command "
            f"topic {self.wait_for_command_subscribers} subscribers")
        self._try_start()

    # --- parameters --------------------------------------------------------------------
    def _declare_setup(self) -> dict[str, Any]:
        """Declare the setup's parameters (the robot section without defaults); raw values."""
        values = declare_robot_section(self)
        for name, default in default_parameters().items():
            if name not in values:
                values[name] = declare_raw(self, name, default,
                                           "controller setup (monopod_control.params)",
                                           read_only=True)
        for key in CHANGE_KEYS:
            name = f"target_changes.{key}"
            values[name] = declare_raw(self, name, None, "target changes at run times t_s, "
                                       "parallel arrays (NaN = unchanged)", read_only=True)
        return values

    # --- start-up handshake --------------------------------------------------------------
    def _try_start(self) -> None:
        """Send stride 1 once this node's sensor subscriptions have matched a publisher each
        and the command topic has its subscribers: the driver starts the run (tick 0) when it
        has stride 1, so tick 0 cannot be sent before the controller listens."""
        if self._started or min(s.get_publisher_count() for s in self._subs) == 0 \
                or self._command_pub.get_subscription_count() < self.wait_for_command_subscribers:
            return
        self._started = True
        self._handshake.cancel()
        self._publish_command(self.stream.initial_command())
        self.get_logger().info("sensor publishers matched: stride 1 sent")

# --- sensor ticks ------------------------------------------------------------------
    def _sensor_callback(self, slot: int):
        sensor, decoder = sensor_registry.SENSORS[slot], sensor_registry.DECODERS[slot]
        cls, bit = sensor.topic.msg_class(), 1 << slot
        cols = [COL[name] for name in sensor.column_names]
        pending, spare, whole = self._pending, self._spare_rows, sensor_registry.COMPLETE_MASK

        def callback(data: bytes) -> None:
            self._seen[slot] += 1
            values = decoder.values(data)
            if values is None:          # not the fixed layout (another frame id, ...)
                try:
                    ns, columns = convert.sensor_values(sensor, deserialize_message(data, cls))
                except Exception as exc:    # rclpy raises bare Exceptions for malformed CDR
                    self.malformed_ticks += 1
                    self.get_logger().error(f"malformed {sensor.topic.name} message: {exc}")
                    return
            else:
                ns, columns = values[0] * 1_000_000_000 + values[1], values[2:]
            entry = pending.get(ns)
            if entry is None:
                entry = pending[ns] = [spare.pop() if spare else np.empty(N_SENSOR_FIELDS), 0]
            row = entry[0]
            for col, value in zip(cols, columns):
                row[col] = value
            entry[1] |= bit
            if entry[1] == whole:
                del pending[ns]
                self._complete(ns, row)
                spare.append(row)
        return callback

    def _complete(self, ns: int, row: np.ndarray) -> None:
        self._rate.add()
        used_before = self.stream.clock.accepted
        out = self.stream.push(ns, row)
        used = self.stream.clock.accepted != used_before and self.stream.fault is None
        if used:
            self.ticks += 1
            self.run_clock.observe(ns)
            est = self.controller.estimate
            footprint = self._soil.push(row, est.x, est.y, est.vx, est.vy,
                                        est.in_contact)
            if footprint is not None:
                self._publish_footprint(footprint)
        elif self.stream.fault is None:
            self.get_logger().debug(f"late tick stamped {ns} ns dropped")
        for stamped in out:
            self._publish_command(stamped)
        if self.stream.fault is not None and not self._reported_fault:
            self._reported_fault = True
            self.get_logger().error(f"{self.stream.fault}; safe command sent (gamma_td=0, "
                                    f"tau_s=0), no more commands until the node restarts")
        self._drop_stale(ns)
        if used and self.ticks % self._estimate_every == 1 % self._estimate_every:
            est = self.controller.estimate
            odom = convert.estimate_to_odometry(est)
            # Stamped like the tick it estimates, in the driver's clock (lockstep flow control
            # of the simulator compares it with its own tick stamps).
            odom.header.stamp = convert.ns_to_time(self.stream.clock.last_ns)
            self._estimate_pub.publish(odom)

    def _drop_stale(self, ns: int) -> None:
        """Forget incomplete ticks that are too old to be used (a message was lost)."""
        newest = self.stream.clock.last_ns if self.stream.clock.last_ns is not None else ns
        horizon = newest - PENDING_KEEP_PERIODS * self._period_ns
        for old in [k for k in self._pending if k < horizon]:
            _, mask = self._pending.pop(old)
            missing = [s.topic.name for i, s in enumerate(sensor_registry.SENSORS)
                       if not mask >> i & 1]
            self.incomplete_ticks += 1
            self._drop_log.event(", ".join(missing), 1, lambda total, old=old, missing=missing: (
                f"{total} ticks dropped up to the one stamped {old} ns: no message on "
                f"{', '.join(missing)}"))

    def _publish_command(self, stamped: Stamped) -> None:
        msg = convert.command_to_msg(stamped.command)
        msg.header.stamp = convert.ns_to_time(stamped.stamp_ns)   # the tick's exact stamp
        self._command_pub.publish(msg)
        self._publish_prediction(stamped)
        cmd = stamped.command
        self.get_logger().debug(f"stride {cmd.stride} at run time {cmd.t:.3f} s: gamma_td="
                                f"{cmd.touchdown_angle:.4f} rad, tau_s={cmd.stance_torque:.3f} N m")

    def _publish_footprint(self, footprint: Footprint) -> None:
        """One footprint on ``/monopod/soil_map``, stamped with the liftoff tick."""
        rows = np.atleast_2d(self._soil.cloud_columns(footprint))
        self._soil_pub.publish(to_cloud(self.stream.clock.last_ns, topics.SOIL_MAP.frame_id,
                                        dict(zip(topics.SOIL_MAP_FIELDS, rows.T))))

    def _publish_prediction(self, stamped: Stamped) -> None:
        """The stride's predicted touchdown point, for viewers (x-MP only logs one), stamped
        like its command."""
        log = self.controller.stride_log
        if not log or log[-1].get("stride") != stamped.command.stride \
                or "predicted_td_x" not in log[-1]:
            return
        msg = PointStamped()
        msg.header.stamp = convert.ns_to_time(stamped.stamp_ns)
        msg.header.frame_id = topics.PREDICTED_TOUCHDOWN.frame_id
        msg.point.x, msg.point.z = (float(log[-1][k]) for k in ("predicted_td_x",
                                                                "predicted_td_y"))
        self._prediction_pub.publish(msg)

    @property
    def commands(self):
        """Every command sent, stride 1 first."""
        return self.stream.commands

    # --- diagnostics ---------------------------------------------------------------------
    def _check_streams(self) -> None:
        now = time.monotonic()
        for slot, count in enumerate(self._seen):
            if count:
                self._last_seen[slot] = now
        self._seen = [0] * len(self._seen)
        silent = frozenset(t.name for t, last in zip(topics.SENSOR_TOPICS, self._last_seen)
                           if now - last > self.sensor_timeout_s)
        if silent and silent != self._silent:
            live = [t.name for t in topics.SENSOR_TOPICS if t.name not in silent]
            why = (f"while {', '.join(live)} stream" if live
                   else "(is the simulator or hardware driver running?)")
            self.get_logger().warning(
                f"no sensor messages on {', '.join(sorted(silent))} for more than "
                f"{self.sensor_timeout_s:g} s {why}")
        elif self._silent and not silent:
            self.get_logger().info("all sensor streams are live")
        self._silent = silent

    def diagnostics(self) -> list[Status]:
        """This node's health (published on ``/diagnostics`` at 1 Hz)."""
        clock, stream = self.stream.clock, self.stream
        rate = self._rate.read(time.monotonic())
        name = self.get_name()
        if not self._started:
            sensors = Status(f"{name}: sensors", Level.STALE,
                             "waiting for publishers on the sensor topics")
        elif self._silent:
            sensors = Status(f"{name}: sensors", Level.ERROR,
                             f"silent: {', '.join(sorted(self._silent))}")
        else:
            sensors = Status(f"{name}: sensors", Level.OK, f"{rate:.0f} ticks/s")
        sensors = dataclasses.replace(sensors, values={
            "rate_hz": rate, "nominal_rate_hz": self.setup.sensor_rate_hz,
            "ticks_used": self.ticks, "ticks_missing": clock.missing,
            "ticks_late": clock.late, "ticks_incomplete": self.incomplete_ticks,
            "ticks_malformed": self.malformed_ticks})
        timebase_error = clock.error is not None
        timebase = Status(
            f"{name}: time base", Level.ERROR if timebase_error else Level.OK,
            clock.error if timebase_error else "sound",
            {"run_time_s": clock.span_s, "origin_ns": clock.origin_ns if clock.origin_ns
             is not None else "none", "max_step_ms": clock.max_step_ns / 1e6,
             "max_gap_ms": clock.limits.max_gap_s * 1e3,
             "max_backstep_ms": clock.limits.max_backstep_s * 1e3})
        estimate_fault = stream.fault is not None and not timebase_error
        estimator = Status(f"{name}: estimator", Level.ERROR if estimate_fault else Level.OK,
                           stream.fault if estimate_fault else "finite and plausible",
                           stream.estimator_health)
        last = stream.commands[-1] if stream.commands else None
        commands = Status(
            f"{name}: commands", Level.ERROR if stream.fault else Level.OK,
            "safe command sent; restart the node" if stream.fault
            else (f"stride {last.stride}" if last else "none yet"),
            {"sent": len(stream.commands), "stride": last.stride if last else 0,
             "speed_target_mps": self.controller.targets.speed_mps,
             "clearance_target_m": self.controller.targets.clearance_m})
        return [sensors, timebase, estimator, commands]


def _log_totals(node: ControllerNode) -> None:
    clock = node.stream.clock
    node.get_logger().info(f"processed {node.ticks} ticks, sent {len(node.commands)} commands, "
                           f"missing {clock.missing}, late {clock.late}, incomplete "
                           f"{node.incomplete_ticks}"
                           + (f"; stopped: {node.stream.fault}" if node.stream.fault else ""))


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_control``; exit 0, or 2 on a bad configuration."""
    return run_node(ControllerNode, label="monopod_control",
                    args=sys.argv if args is None else args, close=_log_totals)


if __name__ == "__main__":
    sys.exit(main())
