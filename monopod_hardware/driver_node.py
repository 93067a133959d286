"""Template hardware driver node (contract v2): what a robot's driver does on the ROS graph.

Copy this node for a real robot and replace the hardware (``hardware`` parameter, an entry of
:data:`HARDWARE` implementing :class:`~monopod_hardware.interface.HardwareInterface`); the rest
is the contract and stays:

1. **Handshake.** Wait until every sensor topic has ``wait_for_subscribers`` subscribers and
   the stride-1 command has arrived (transient local: it may have been sent before we
   started). Then release the robot: that tick is tick 0, the run's start.
2. **Tick loop** on the wall clock at ``sensors.rate_hz``: ``read`` the hardware, stamp the tick (the stamp is the sampling time on the driver's clock; here
   the epoch clock of the release plus k periods, plus optional injected jitter), run the
   driver law (:class:`monopod_msgs_py.driver.DriverLoop`: contact rule, decision ticks,
   command matching, safe hold), ``write`` the torque, publish the three sensor messages
   with one stamp. Ticks are due on absolute deadlines; the process runs in SCHED_FIFO
   where permitted (``realtime_priority``, :mod:`monopod_msgs_py.rt_sched`), and a loop
   that falls behind still sleeps a little each tick.
3. **Commands** are taken straight from the subscription every tick (not by an executor
   ``spin_once``, ~0.3 ms a call), dated on arrival with the driver's clock; they apply from
   the next tick, matched by stride index; the safe command after ``command_timeout_s`` of
   tick stamps without one.
4. ``/diagnostics`` at 1 Hz: tick rate, late ticks, dropped ticks (injected), commands
   received, late and unanswered, safe holds, command latency.

Test knobs of the mock (``stamps.*``) inject what real buses do: jitter, dropped ticks, a
tick's message sent late. A ``report_file`` gets the run's figures as JSON at exit.

Run: ``python -m monopod_hardware.driver_node --ros-args --params-file mars.yaml``
(console script ``monopod_driver``).
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import collections
import dataclasses
import gc
import json
import random
import statistics
import sys
import time
from pathlib import Path
from typing import Any, Callable

from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node

from monopod_hardware.interface import HardwareInterface, Reading
from monopod_hardware.mock_hopper import MockHopper, MockHopperParams
from monopod_msgs_py import convert, sensor_registry, topics
from monopod_msgs_py.contact_rule import ContactThresholds
from monopod_msgs_py.diagnostics import Level, RateMeter, RunClock, Status
from monopod_msgs_py.driver import COMMAND_TIMEOUT_S, DriverLoop, DriverParams
from monopod_msgs_py.node_main import EXIT_OK, LoopBeat, run_node, running, spin_until
from monopod_msgs_py.node_params import (ParamError, console_main, declare, declare_raw,
                                         declare_robot_section, refuse_unknown,
                                         robot_section_from)
from monopod_msgs_py.robot import RobotParams
from monopod_msgs_py.rt_sched import (BEHIND_SLEEP_S, DEFAULT_PRIORITY, GC_EVERY_TICKS,
                                      TIMER_SPIN_TICKS, no_full_collections,
                                      set_realtime_priority, take_messages, wait_until)
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, SENSOR_FIELDS
from monopod_msgs_py.sensors import SensorNoise

NODE_NAME = "monopod_driver"
EXIT_ROBOT_FAILED = 1
ACK_TIMEOUT_S = 2.0


@dataclasses.dataclass(frozen=True)
class DriverConfig:
    """Everything the driver node reads from its parameters."""

    robot: RobotParams
    gravity_mps2: float
    driver: DriverParams
    sensors: SensorNoise
    thresholds: ContactThresholds
    command_timeout_s: float
    mock: MockHopperParams


HARDWARE: dict[str, Callable[[DriverConfig], HardwareInterface]] = {
    "mock": lambda config: MockHopper(config.mock),
}
"""Hardware by the ``hardware`` parameter: add your robot's class here."""


class DriverNode(Node):
    """The template driver (module docstring).

    Parameters (ROS)
    ----------------
    hardware : str
        Key of :data:`HARDWARE`.
    robot.*, gravity_mps2, sensors.*, thresholds.* : float
        The robot-and-contact section (:mod:`monopod_msgs_py.robot_section`): robot and g
        required; the sensor model (the mock's noise, the contact rule's noise floor); the
        contact rule, derived from them unless given.
    driver.kp_Nm_per_rad, driver.kd_Nms_per_rad : float
        Flight servo gains.
    sensors.* : float
        Tick rate and noise model (the mock's noise; the contact rule's noise floor).
    command_timeout_s, startup_timeout_s, wait_for_subscribers, duration_s
        Safe hold after a decision tick [s of tick stamps]; handshake wait [s, wall]; sensor
        subscribers needed before tick 0; run length (0: until Ctrl-C).
    realtime_priority : int
        SCHED_FIFO priority of the driver process where permitted (0, the default: normal
        scheduling; ``monopod launch --hardware mock`` sets 50, as for the simulator).
    stamps.origin : str
        ``epoch`` (wall clock at the release) or ``zero``.
    stamps.jitter_s, stamps.drop_probability, stamps.late_probability : float
        Injected: uniform stamp jitter (+-), ticks not published, ticks whose IMU message is
        sent after the next tick's messages.
    mock.* : float
        The mock's ground and release state (:class:`MockHopperParams`).
    seed : int
        Noise and injection seed.
    report_file : str
        JSON figures of the run written at exit ("" = none).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        p = self._param
        self.hardware_name = p("hardware", "mock", "hardware: " + ", ".join(HARDWARE), str,
                               lambda v: v in HARDWARE, f"(one of {', '.join(HARDWARE)})")
        section_values = declare_robot_section(self)
        base = DriverParams()
        gains = DriverParams(p("driver.kp_Nm_per_rad", base.kp_Nm_per_rad, "flight servo Kp",
                               float), p("driver.kd_Nms_per_rad", base.kd_Nms_per_rad,
                                         "flight servo Kd", float))
        timeout = p("command_timeout_s", COMMAND_TIMEOUT_S,
                    "safe hold after a decision tick without a command [s]", float,
                    lambda v: v > 0, "> 0")
        self.startup_timeout_s = p("startup_timeout_s", 60.0, "handshake wait [s, wall]",
                                   float, lambda v: v > 0, "> 0")
        self.wait_for_subscribers = p("wait_for_subscribers", 1,
                                      "subscribers per sensor topic before tick 0", int,
                                      lambda v: v >= 0, ">= 0")
        self.duration_s = p("duration_s", 0.0, "run length [s] (0: until Ctrl-C)", float,
                            lambda v: v >= 0, ">= 0")
        self.realtime_priority = p("realtime_priority", 0,
                                   f"SCHED_FIFO priority where permitted (0: normal "
                                   f"scheduling; monopod launch sets {DEFAULT_PRIORITY})", int,
                                   lambda v: 0 <= v <= 99, "in [0, 99]")
        self.origin = p("stamps.origin", "epoch", "stamp clock: epoch or zero", str,
                        lambda v: v in ("epoch", "zero"), "(epoch or zero)")
        probability = (lambda v: 0.0 <= v < 1.0, "in [0, 1)")
        self.jitter_ns = round(1e9 * p("stamps.jitter_s", 0.0, "injected stamp jitter +- [s]",
                                       float, lambda v: v >= 0, ">= 0"))
        self.drop_probability = p("stamps.drop_probability", 0.0, "injected: ticks not sent",
                                  float, *probability)
        self.late_probability = p("stamps.late_probability", 0.0,
                                  "injected: a tick's IMU message sent after the next tick",
                                  float, *probability)
        seed = p("seed", 0, "noise and injection seed", int)
        self.report_file = p("report_file", "", "JSON report written at exit", str)
        defaults = MockHopperParams()
        mock = {name: p(f"mock.{name}", getattr(defaults, name), f"mock hardware {name}",
                        int if name == "substeps" else float)
                for name in ("ground_stiffness_N_per_m", "ground_damping_Ns_per_m", "friction",
                             "friction_damping_Ns_per_m", "substeps", "height_m", "speed_mps")}
        declare_raw(self, "executor", "events", "executor: events or single_threaded")
        refuse_unknown(self)
        section = robot_section_from(section_values)
        robot, gravity, noise = section.robot, section.gravity_mps2, section.sensors
        thresholds = section.contact_thresholds
        try:
            self.config = DriverConfig(robot, gravity, gains, noise, thresholds, timeout,
                                       MockHopperParams(robot, gravity, sensors=noise,
                                                        seed=seed, **mock))
        except ValueError as exc:
            raise ParamError(str(exc)) from None
        self.hardware = HARDWARE[self.hardware_name](self.config)
        self.law = DriverLoop(gains, thresholds, robot.torque_limit_Nm, timeout)
        self._rng = random.Random(seed + 1)
        self.period_ns = round(1e9 / noise.rate_hz)
        # Serialized publications of the registry's fixed layouts (no message objects).
        self._pubs = [self.create_publisher(
            s.topic.msg_class(), s.topic.name,
            dataclasses.replace(s.topic.qos, depth=topics.SENSOR_WRITER_DEPTH).profile())
            for s in sensor_registry.SENSORS]
        self._encoder = sensor_registry.TickEncoder()
        self._late_slot = len(self._pubs) - 1      # the injected late message: the last one
        self._command_sub = self.create_subscription(
            topics.STRIDE_COMMAND.msg_class(), topics.STRIDE_COMMAND.name, self._on_command,
            topics.STRIDE_COMMAND.qos.profile())
        self._rate = RateMeter(time.monotonic())
        self._published = self._published_read = 0
        # Commands as they arrived: (command, stamp, arrival on the driver's clock).
        self._inbox: collections.deque = collections.deque()
        self.run_clock = RunClock()     # the driver's clock, from its first tick
        self._origin_ns = 0
        self._tick = -1
        self._row = [0.0] * N_SENSOR_FIELDS
        self._torque = 0.0
        self._held: Any = None
        self.commands_received = 0
        self.malformed_commands = 0
        self.dropped = self.late_sent = self.late_wall_ticks = 0
        self.status = "starting"
        self.get_logger().info(
            f"driver ({self.hardware_name} hardware, contract {topics.CONTRACT_VERSION}): "
            f"g={gravity:g} m/s^2, M+m={robot.total_mass_kg:g} kg, contact "
            f"{thresholds.touchdown_N:.3g}/{thresholds.liftoff_N:.3g} N, servo "
            f"{gains.kp_Nm_per_rad:g}/{gains.kd_Nms_per_rad:g}, ticks at {noise.rate_hz:g} Hz, "
            f"command timeout {timeout:g} s")
        self.get_logger().info(section.describe())

    def _param(self, name: str, default: Any, description: str, kind: type,
               check: Callable[[Any], bool] | None = None, accepted: str = "") -> Any:
        return declare(self, name, default, description, kind, check, accepted)

    # --- commands ----------------------------------------------------------------------
    def _on_command(self, msg: Any) -> None:
        """Decode and date a command on arrival (the executor's callback, or taken by the
        tick loop); it applies from the next tick."""
        try:
            cmd = convert.msg_to_command(msg)
        except ValueError as exc:
            self.malformed_commands += 1
            self.get_logger().error(f"ignoring malformed stride command: {exc}")
            return
        self.commands_received += 1
        self._inbox.append((cmd, convert.time_to_ns(msg.header.stamp), self._now_ns()))

    def _poll_commands(self) -> None:
        """During the run: take the commands that arrived, without the executor's
        ``spin_once`` (the executor, spun for its timers, may take one too: same handler)."""
        take_messages(self._command_sub, self._on_command)

    def _take_commands(self) -> None:
        """Apply what arrived, in order (before a tick, or in the handshake)."""
        while self._inbox:
            cmd, stamp_ns, arrived_ns = self._inbox.popleft()
            if self.law.on_command(cmd.stride, stamp_ns, cmd.touchdown_angle,
                                   cmd.stance_torque, arrived_ns):
                self.get_logger().debug(f"stride {cmd.stride} in force")

    def _has_stride1(self) -> bool:
        """Handshake (main thread, no ticks yet): whether a command is in force."""
        self._take_commands()
        return self.law.selector.stride is not None

    def _now_ns(self) -> int:
        """The robot's time: the nominal stamp of the latest tick (a command taken now
        applies from the next one). When the tick loop lags the wall clock, this is what the
        robot experiences, so the driver's own delays never count as the controller's; on
        hardware it is the clock now."""
        if self._tick < 0:
            return 0
        return self._origin_ns + self._tick * self.period_ns

    # --- the run -----------------------------------------------------------------------
    def run(self, executor: Executor) -> int:
        """Handshake, then the tick loop until ``duration_s`` or Ctrl-C; exit code.

        One thread: the tick loop takes the commands straight from the subscription each
        tick (a few us) and spins the executor only every :data:`TIMER_SPIN_TICKS` ticks, for
        diagnostics and heartbeat (``spin_once`` costs ~0.3 ms a call on a slow machine).
        A tick thread beside an executor thread was tried: on the loaded machine it did not
        help (the ticks themselves, ~1 ms of message building and publishing each, were
        the limit) and it added the GIL between the two.
        """
        if not spin_until(executor, lambda: min(
                p.get_subscription_count() for p in self._pubs) >= self.wait_for_subscribers,
                self.startup_timeout_s) and running():
            self.get_logger().warning("starting with too few sensor subscribers")
        if not spin_until(executor, self._has_stride1, self.startup_timeout_s) and running():
            self.get_logger().warning(f"no stride-1 command within {self.startup_timeout_s:g} "
                                      f"s; starting on the safe command")
        if not running():
            # Stopped in the handshake: the robot was never released, no tick published.
            self.status = "interrupted"
            self.get_logger().info("stopped before the release: no tick sent")
            return EXIT_OK
        self.get_logger().info(f"scheduling: {set_realtime_priority(self.realtime_priority)}")
        n_ticks = round(self.duration_s * 1e9 / self.period_ns) + 1 if self.duration_s else None
        with no_full_collections():
            self._start_mono = time.monotonic_ns()
            self._origin_ns = time.time_ns() if self.origin == "epoch" else 0
            self.run_clock.observe(self._origin_ns)   # diagnostics from here on: robot's clock
            self.status = "running"
            self.get_logger().info(f"released: tick 0 stamped {self._origin_ns} ns")
            k, failure = self._tick_loop(executor, n_ticks)
        for pub in self._pubs:
            pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
        self.status = failure or ("done" if running() else "interrupted")
        law = self.law
        summary = (f"{k} ticks, {self.dropped} dropped, {self.late_sent} sent late, "
                   f"{law.decisions} decisions, {self.commands_received} commands, "
                   f"{law.late_commands} late, {law.unanswered} unanswered, {law.timeouts} "
                   f"safe holds")
        if failure:
            self.get_logger().error(f"robot failed ({failure}) after {summary}")
            return EXIT_ROBOT_FAILED
        self.get_logger().info(f"finished: {summary}")
        return EXIT_OK

    def _tick_loop(self, executor: Executor, n_ticks: int | None) -> tuple[int, str | None]:
        """Ticks on absolute deadlines until ``n_ticks`` (None: until stopped) or the
        hardware fails; (ticks run, the failure or None)."""
        k, failure = 0, None
        beat = LoopBeat(self)
        while running() and (n_ticks is None or k < n_ticks):
            beat(time.monotonic_ns())
            if k % GC_EVERY_TICKS == 0:
                gc.collect(0)
            if k % TIMER_SPIN_TICKS == 0:
                executor.spin_once(timeout_sec=0)       # diagnostics, heartbeat
            due = self._start_mono + k * self.period_ns
            wait_until(due)
            if time.monotonic_ns() - due > self.period_ns:
                self.late_wall_ticks += 1
                # Behind: catch up, but never flat out. A SCHED_FIFO loop that stops sleeping
                # keeps the rest of the graph (the controller) off its core; measured on a
                # loaded machine: 5 of 85 commands in time, the robot fell.
                time.sleep(BEHIND_SLEEP_S)
            # Every tick, also when catching up after a stall: a command that waits behind a
            # burst of ticks would be late in the robot's time.
            self._poll_commands()
            self._take_commands()
            self._tick = k
            self._on_tick(k)
            failure = self.hardware.failed()
            if failure:
                break
            k += 1
        return k, failure

    def _on_tick(self, k: int) -> None:
        reading: Reading = self.hardware.read(k * self.period_ns / 1e9)
        stamp = self._origin_ns + k * self.period_ns
        if self.jitter_ns:
            stamp += self._rng.randint(-self.jitter_ns, self.jitter_ns)
        self.run_clock.observe(stamp)
        # The law runs on every sample, published or not (a lost message is the bus's fault).
        torque_before = self._torque
        self._torque = self.law.step(stamp, reading.force_axial, reading.leg_angle,
                                     reading.leg_angle_rate)
        self.hardware.write(self._torque)
        if self._rng.random() < self.drop_probability:
            self.dropped += 1
            return
        row = self._row
        for name in SENSOR_FIELDS[1:]:
            row[COL[name]] = getattr(reading, name)
        extras = {"hip_torque": torque_before, **{
            name: getattr(reading, name) for name in sensor_registry.HARDWARE_VALUES
            if name in sensor_registry.EXTRAS}}
        msgs = self._encoder.encode(row, tuple(extras[n] for n in sensor_registry.EXTRAS),
                                    stamp_ns=stamp)
        self._published += 1
        held, self._held = self._held, None
        late = self._rng.random() < self.late_probability
        for i, (pub, msg) in enumerate(zip(self._pubs, msgs)):
            if late and i == self._late_slot:
                self._held = msg        # this tick's IMU goes out after the next tick's
                self.late_sent += 1
            else:
                pub.publish(msg)
        if held is not None:
            self._pubs[self._late_slot].publish(held)

    # --- diagnostics -------------------------------------------------------------------
    def diagnostics(self) -> list[Status]:
        """This node's health."""
        # The tick loop only counts; the meter reads the count.
        published = self._published
        self._rate.add(published - self._published_read)
        self._published_read = published
        law, rate = self.law, self._rate.read(time.monotonic())
        latency = sorted(law.latency_ns)
        level = Level.WARN if law.selector.safe and self.status == "running" else Level.OK
        return [
            Status(f"{NODE_NAME}: sensors", Level.OK if rate > 0 else Level.STALE,
                   f"{rate:.0f} ticks/s ({self.status})",
                   {"rate_hz": rate, "nominal_rate_hz": 1e9 / self.period_ns,
                    "ticks": self._tick + 1, "ticks_late_wall": self.late_wall_ticks,
                    "ticks_dropped_injected": self.dropped, "ticks_sent_late": self.late_sent}),
            Status(f"{NODE_NAME}: commands", level,
                   "holding the safe command" if law.selector.safe else
                   f"stride {law.selector.stride} in force",
                   {"received": self.commands_received, "late": law.late_commands,
                    "unanswered": law.unanswered, "safe_holds": law.timeouts,
                    "ignored_older": law.selector.ignored, "malformed": self.malformed_commands,
                    "latency_median_ms": statistics.median(latency) / 1e6 if latency else
                    float("nan"),
                    "latency_max_ms": latency[-1] / 1e6 if latency else float("nan")})]

    def report(self) -> dict[str, Any]:
        """The run's figures (``report_file``)."""
        law = self.law
        return {"status": self.status, "ticks": self._tick + 1, "dropped": self.dropped,
                "sent_late": self.late_sent, "late_wall_ticks": self.late_wall_ticks,
                "decisions": law.decisions, "commands_received": self.commands_received,
                "late_commands": law.late_commands, "unanswered": law.unanswered,
                "safe_holds": law.timeouts, "latency_ns": law.latency_ns,
                "origin_ns": self._origin_ns,
                "apexes": getattr(self.hardware, "apexes", [])}


def _close(node: DriverNode) -> None:
    if node.report_file:
        Path(node.report_file).write_text(json.dumps(node.report(), indent=1) + "\n")


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_driver``: 0 done, 1 the robot failed, 2 bad parameters."""
    return console_main(args, NODE_NAME, __doc__, lambda argv: run_node(
        DriverNode, label=NODE_NAME, args=argv, body=lambda node, executor: node.run(executor),
        close=_close))


if __name__ == "__main__":
    sys.exit(main())
