"""Controller node: sensor ticks in, one stride command per liftoff out.

Subscribes only to the three sensor topics of the contract (never to ground truth or
``/clock``), assembles the three messages of each stamp into one tick row, feeds the controller
facade one tick at a time (bit-identical to the headless runner's batches) and publishes the
command of each liftoff tick on ``/monopod/stride_command``, stride 1's at start-up (transient
local: a simulator or driver that starts later still gets it). Its whole configuration is ROS
parameters (:mod:`monopod_control.params`); ``monopod launch`` writes them from a scenario.

Run: ``python -m monopod_control.node --ros-args --params-file control.yaml``
(console script ``monopod_control``).
"""
from __future__ import annotations

import dataclasses
import sys
import time
from typing import Any

import numpy as np
from geometry_msgs.msg import PointStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState

from monopod_control.params import TargetSchedule, default_parameters, from_parameters
from monopod_msgs_py import convert, topics
from monopod_msgs_py.node_main import run_node
from monopod_msgs_py.samples import COL, N_SENSOR_FIELDS, StrideCommand

# The controller must not lose a tick (docs/contract.md): a lockstep simulator may publish a
# whole stride (~300 ticks) before it waits for the next command, so the queue holds about a
# second of ticks instead of the contract's 100. Depth is not part of QoS matching.
SENSOR_QUEUE_DEPTH = 1000
STREAM_CHECK_PERIOD_S = 1.0


def _warm_up(setup) -> None:
    """Run a throwaway controller over one synthetic hop so that every compiled kernel is
    loaded (or compiled, seconds on a cold cache) before the first real tick arrives."""
    ticks = np.zeros((60, N_SENSOR_FIELDS))
    ticks[:, COL["t"]] = np.arange(60) / setup.sensor_rate_hz
    ticks[:, COL["leg_length"]] = setup.robot.leg_rest_length_m
    stance = slice(10, 40)
    ticks[stance, COL["force_axial"]] = 10.0 * setup.thresholds.touchdown_N
    ticks[stance, COL["leg_length"]] *= 0.98
    ticks[stance, COL["accel_z"]] = 2.0 * setup.gravity_mps2
    controller = setup.build()
    controller.initial_command()
    for row in ticks:
        controller.process(row[np.newaxis, :])


def _descriptor(description: str, **kwargs: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=description, **kwargs)


class ControllerNode(Node):
    """The controller facade on the ROS graph.

    Parameters (ROS)
    ----------------
    robot.*, gravity_mps2, thresholds.*, initial.*, controller.*, sensor_rate_hz,
    target_changes.{t_s,speed_mps,clearance_m}
        The controller setup (:class:`monopod_control.params.ControllerSetup`), read-only.
    estimate_rate_hz : float
        Publishing rate of ``/monopod/state_estimate`` in tick time (decimated).
    sensor_timeout_s : float
        Wall time without messages on a sensor topic after which the node warns, naming it.
    executor : str
        ``events`` (default) or ``single_threaded``; read by :func:`main`.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("monopod_control", **kwargs)
        values = {}
        for name, default in default_parameters().items():
            values[name] = self.declare_parameter(
                name, default, _descriptor("controller setup (monopod_control.params)",
                                           read_only=True)).value
        for key in ("t_s", "speed_mps", "clearance_m"):
            name = f"target_changes.{key}"
            values[name] = self.declare_parameter(
                name, Parameter.Type.DOUBLE_ARRAY,
                _descriptor("target changes, parallel arrays (NaN = unchanged)",
                            read_only=True)).value
        self.setup = from_parameters(values)
        estimate_rate = self.declare_parameter(
            "estimate_rate_hz", topics.ESTIMATE_RATE_HZ,
            _descriptor("state estimate publishing rate in tick time [Hz]")).value
        self.sensor_timeout_s = self.declare_parameter(
            "sensor_timeout_s", 2.0,
            _descriptor("warn when a sensor topic is silent this long [s, wall]")).value
        self.declare_parameter("executor", "events",
                               _descriptor("executor: events or single_threaded"))
        if not estimate_rate > 0 or not self.sensor_timeout_s > 0:
            raise ValueError("estimate_rate_hz and sensor_timeout_s must be > 0")

        _warm_up(self.setup)
        self.controller = self.setup.build()
        rate = self.setup.sensor_rate_hz
        self._period_ns = round(1e9 / rate)
        self._rate_hz = rate
        self._estimate_every = max(1, round(rate / estimate_rate))
        self._schedule = TargetSchedule(self.setup)
        self._row = np.empty(N_SENSOR_FIELDS)
        # Messages of ticks not yet complete, by stamp [ns]: [foot_force, joint_states, imu].
        self._pending: dict[int, list] = {}
        self._last_ns: int | None = None
        self.ticks = 0
        self.missed_ticks = 0
        self.commands: list[StrideCommand] = []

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
        sensor_qos = dataclasses.replace(topics.SENSOR_QOS, depth=SENSOR_QUEUE_DEPTH).profile()
        for slot, (topic, cls) in enumerate(zip(topics.SENSOR_TOPICS,
                                                (WrenchStamped, JointState, Imu))):
            self.create_subscription(cls, topic.name, self._sensor_callback(slot), sensor_qos)
        self._seen = [0] * len(topics.SENSOR_TOPICS)
        self._last_seen = [time.monotonic()] * len(topics.SENSOR_TOPICS)
        self._silent: frozenset[str] = frozenset()
        # Wall clock on purpose: a stream check must fire even when no sim time flows.
        self.create_timer(STREAM_CHECK_PERIOD_S, self._check_streams,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish_command(self.controller.initial_command())
        self.get_logger().info(
            f"controller {self.setup.controller.algorithm} ready: speed target "
            f"{self.controller.targets.speed_mps} m/s, clearance "
            f"{self.controller.targets.clearance_m} m, ticks at {rate:g} Hz")

    # --- sensor ticks ------------------------------------------------------------------
    def _sensor_callback(self, slot: int):
        def callback(msg: Any) -> None:
            self._seen[slot] += 1
            ns = convert.time_to_ns(msg.header.stamp)
            parts = self._pending.setdefault(ns, [None, None, None])
            parts[slot] = msg
            if None not in parts:
                self._complete(ns)
        return callback

    def _complete(self, ns: int) -> None:
        # Each topic is delivered in order, so when a tick completes every older tick has
        # completed too, unless one of its messages was lost: drop those ticks, loudly.
        for old in [k for k in self._pending if k < ns]:
            missing = [t.name for t, m in zip(topics.SENSOR_TOPICS, self._pending.pop(old))
                       if m is None]
            self.get_logger().error(f"tick t={old / 1e9:.3f} s dropped: no message on "
                                    f"{', '.join(missing)}")
        wrench, joints, imu = self._pending.pop(ns)
        if self._last_ns is not None and ns != self._last_ns + self._period_ns:
            gap = round((ns - self._last_ns) / self._period_ns) - 1
            self.missed_ticks += max(gap, 0)
            self.get_logger().error(f"sensor ticks out of sequence: {gap} missing before "
                                    f"t={ns / 1e9:.3f} s; lockstep results are now invalid")
        self._last_ns = ns
        try:
            row = convert.msgs_to_tick(wrench, joints, imu, out=self._row)
        except ValueError as exc:
            self.get_logger().error(f"malformed sensor tick at t={ns / 1e9:.3f} s: {exc}")
            return
        self._process(row)

    def _process(self, row: np.ndarray) -> None:
        tick = round(row[0] * self._rate_hz)
        # Same rule as the headless runner: a change dated tick k applies before tick k.
        for change in self._schedule.due(tick):
            self.controller.set_targets(speed_mps=change.speed_mps,
                                        clearance_m=change.clearance_m)
        for cmd in self.controller.process(row[np.newaxis, :]):
            self._publish_command(cmd)
        self.ticks += 1
        if tick % self._estimate_every == 0:
            self._estimate_pub.publish(convert.estimate_to_odometry(self.controller.estimate))

    def _publish_command(self, cmd: StrideCommand) -> None:
        self.commands.append(cmd)
        self._command_pub.publish(convert.command_to_msg(cmd))
        self._publish_prediction(cmd)
        self.get_logger().debug(f"stride {cmd.stride} at t={cmd.t:.3f} s: gamma_td="
                                f"{cmd.touchdown_angle:.4f} rad, tau_s={cmd.stance_torque:.3f} N m")

    def _publish_prediction(self, cmd: StrideCommand) -> None:
        """The stride's predicted touchdown point, for viewers (x-MP only logs one)."""
        log = self.controller.stride_log
        if not log or log[-1].get("stride") != cmd.stride or "predicted_td_x" not in log[-1]:
            return
        msg = PointStamped()
        msg.header.stamp = convert.seconds_to_time(cmd.t)
        msg.header.frame_id = topics.PREDICTED_TOUCHDOWN.frame_id
        msg.point.x, msg.point.z = (float(log[-1][k]) for k in ("predicted_td_x",
                                                                "predicted_td_y"))
        self._prediction_pub.publish(msg)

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


def _log_totals(node: ControllerNode) -> None:
    node.get_logger().info(f"processed {node.ticks} ticks, sent "
                           f"{len(node.commands)} commands, missed {node.missed_ticks}")


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_control``; exit 0, or 2 on a bad configuration."""
    return run_node(ControllerNode, label="monopod_control",
                    args=sys.argv if args is None else args, close=_log_totals)


if __name__ == "__main__":
    sys.exit(main())
