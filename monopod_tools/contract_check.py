"""``monopod contract check``: check a running graph's driver side against the contract.

Joins the graph (the caller's ``ROS_DOMAIN_ID``), listens to the sensor topics for
``--duration`` seconds with the contract's QoS, and checks whatever publishes them -- our
simulator or a hardware driver -- and whatever consumes the stride commands:

* endpoints: at least one publisher per sensor topic, the contract's type, offered QoS equal to
  the contract's and compatible with a contract subscriber; at least one command subscriber,
  whose requested QoS is compatible with the contract's command publisher;
* messages: frame ids, joint names and array lengths, one message per tick on each topic (the
  stamps lie on the tick grid without gaps or repeats, in stamp time, since a lockstep
  simulator's wall rate is whatever the graph allows), the same stamps on all three topics,
  and plausible units and ranges (finite values, specific force reading about +g on average,
  orientation marked as not measured).

Prints one line per check and exits 0 if every check passes, 1 otherwise.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from monopod_msgs_py import topics
from monopod_tools.errors import UsageError

DISCOVERY_S = 1.5
RECEIVE_DEPTH = 5000
STAMP_TOLERANCE_NS = 1000           # stamps are rounded to the nanosecond: 1 us is generous
SHARED_STAMP_FRACTION = 1.0
# Plausibility bounds (loose on purpose: they catch wrong units and signs, not bad physics).
MAX_FORCE_N = 5000.0
MAX_LEG_ANGLE_RAD = math.pi / 2
MAX_LEG_LENGTH_M = 2.0
MAX_RATE = 200.0                    # rad/s and m/s
MAX_SPECIFIC_FORCE_MPS2 = 500.0
MEAN_SPECIFIC_FORCE_Z = (0.5, 30.0)  # m/s^2: +g of some planet, not -g, not mm/s^2


@dataclass
class Check:
    """One line of the report."""

    ok: bool
    what: str
    detail: str = ""

    def line(self) -> str:
        """``PASS|FAIL  what: detail``."""
        return f"{'PASS' if self.ok else 'FAIL'}  {self.what}" + (f": {self.detail}"
                                                                  if self.detail else "")


def _endpoint_checks(node, received: dict) -> list[Check]:
    from rclpy.qos import QoSCompatibility, qos_check_compatible
    checks = []
    for topic in topics.SENSOR_TOPICS:
        pubs = [p for p in node.get_publishers_info_by_topic(topic.name)
                if p.node_name != node.get_name()]
        checks.append(Check(bool(pubs), f"{topic.name} has a publisher",
                            ", ".join(f"{p.node_namespace.rstrip('/')}/{p.node_name}"
                                      for p in pubs) or "none"))
        want = topic.qos.profile()
        for p in pubs:
            who = f"{topic.name} from {p.node_name}"
            checks.append(Check(p.topic_type == topic.ros_type, f"{who} type",
                                f"{p.topic_type} (contract {topic.ros_type})"))
            q = p.qos_profile
            same = q.reliability == want.reliability and q.durability == want.durability
            compat, reason = qos_check_compatible(q, want)
            checks.append(Check(same and compat != QoSCompatibility.ERROR, f"{who} QoS",
                                f"{q.reliability.name.lower()}, {q.durability.name.lower()}"
                                + (f" ({reason})" if reason else "")))
    topic = topics.STRIDE_COMMAND
    subs = [s for s in node.get_subscriptions_info_by_topic(topic.name)
            if s.node_name != node.get_name()]
    checks.append(Check(bool(subs), f"{topic.name} has a consumer",
                        ", ".join(s.node_name for s in subs) or "none"))
    for s in subs:
        # The contract fixes reliability and durability only; a discovered subscription
        # reports unset deadline/liveliness as "infinite", which qos_check_compatible would
        # flag against the contract's unset values.
        q = s.qos_profile
        compat = (q.reliability.name in ("RELIABLE", "BEST_EFFORT")
                  and q.durability.name in ("VOLATILE", "TRANSIENT_LOCAL"))
        checks.append(Check(s.topic_type == topic.ros_type and compat,
                            f"{topic.name} consumer {s.node_name}",
                            f"{s.topic_type}, {q.reliability.name.lower()}, "
                            f"{q.durability.name.lower()}"))
    from monopod_msgs_py import convert
    bad = []
    for msg in received[topic.name]:
        try:
            convert.msg_to_command(msg)
        except ValueError as exc:
            bad.append(str(exc))
    if received[topic.name]:
        checks.append(Check(not bad, f"{topic.name} messages decode",
                            bad[0] if bad else f"{len(received[topic.name])} commands seen"))
    return checks


def _stream_checks(received: dict, arrival: dict) -> list[Check]:
    from monopod_msgs_py import convert
    checks = []
    period_ns = round(1e9 / topics.SENSOR_RATE_HZ)
    stamps = {}
    for topic in topics.SENSOR_TOPICS:
        msgs = received[topic.name]
        checks.append(Check(len(msgs) > 1, f"{topic.name} messages", f"{len(msgs)} received"))
        if len(msgs) < 2:
            continue
        frames = {m.header.frame_id for m in msgs}
        checks.append(Check(frames == {topic.frame_id}, f"{topic.name} frame_id",
                            ", ".join(repr(f) for f in sorted(frames))
                            + f" (contract {topic.frame_id!r})"))
        ns = np.array([convert.time_to_ns(m.header.stamp) for m in msgs])
        stamps[topic.name] = set(ns.tolist())
        steps = np.diff(ns)
        off_grid = int(np.sum(np.abs(steps - period_ns) > STAMP_TOLERANCE_NS))
        wall = arrival[topic.name][-1] - arrival[topic.name][0]
        checks.append(Check(off_grid == 0, f"{topic.name} one message per tick",
                            f"{1e9 / np.median(steps):.1f} Hz in stamp time (contract "
                            f"{topics.SENSOR_RATE_HZ:g} Hz), {off_grid} gaps or repeats; "
                            f"{(len(msgs) - 1) / max(wall, 1e-9):.1f} msg/s wall"))
        checks.append(_values_check(topic, msgs))
    if len(stamps) == len(topics.SENSOR_TOPICS):
        # Only the window all three subscriptions listened to: they matched at different
        # instants, and the last tick may still be in flight on one topic.
        lo = max(min(v) for v in stamps.values())
        hi = min(max(v) for v in stamps.values())
        window = [{ns for ns in v if lo <= ns <= hi} for v in stamps.values()]
        shared = set.intersection(*window)
        union = set.union(*window)
        frac = len(shared) / len(union)
        checks.append(Check(frac >= SHARED_STAMP_FRACTION, "sensor topics share stamps",
                            f"{100 * frac:.2f}% of {len(union)} ticks on all three topics"))
    return checks


def _values_check(topic: topics.Topic, msgs: list) -> Check:
    """Units, ranges and layout of one sensor topic's messages."""
    problems = []
    if topic is topics.FOOT_FORCE:
        f = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z] for m in msgs])
        if not np.all(np.isfinite(f)) or np.abs(f).max() > MAX_FORCE_N:
            problems.append(f"force beyond {MAX_FORCE_N:g} N or not finite")
        if np.any(f[:, 1] != 0.0):
            problems.append("force.y must be 0 (planar sensor)")
        if f[:, 2].max() <= 0.0:
            problems.append("axial force force.z never compressive (> 0)")
    elif topic is topics.JOINT_STATES:
        for m in msgs:
            if sorted(m.name) != sorted(topics.JOINT_NAMES) or not (
                    len(m.position) == len(m.velocity) == len(m.effort) == len(m.name)):
                problems.append(f"names {list(m.name)} with {len(m.position)}/"
                                f"{len(m.velocity)}/{len(m.effort)} values (need "
                                f"{list(topics.JOINT_NAMES)}, one value each)")
                break
        else:
            idx = [list(msgs[0].name).index(n) for n in topics.JOINT_NAMES]
            pos = np.array([[m.position[i] for i in idx] for m in msgs])
            vel = np.array([[m.velocity[i] for i in idx] for m in msgs])
            if np.abs(pos[:, 0]).max() > MAX_LEG_ANGLE_RAD:
                problems.append("leg_angle beyond +-90 deg (radians?)")
            if not (0.0 < pos[:, 1].min() and pos[:, 1].max() < MAX_LEG_LENGTH_M):
                problems.append(f"leg_length outside (0, {MAX_LEG_LENGTH_M:g}) m")
            if not np.all(np.isfinite(vel)) or np.abs(vel).max() > MAX_RATE:
                problems.append("joint velocities not finite or implausible")
    else:
        if any(m.orientation_covariance[0] != -1.0 for m in msgs):
            problems.append("orientation_covariance[0] must be -1 (orientation not measured)")
        acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y,
                         m.linear_acceleration.z] for m in msgs])
        gyro = np.array([[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z]
                         for m in msgs])
        if not np.all(np.isfinite(acc)) or np.abs(acc).max() > MAX_SPECIFIC_FORCE_MPS2:
            problems.append("specific force not finite or implausible")
        lo, hi = MEAN_SPECIFIC_FORCE_Z
        if not lo < acc[:, 2].mean() < hi:
            problems.append(f"mean linear_acceleration.z {acc[:, 2].mean():.2f} m/s^2 is not "
                            f"+g (specific force, z up)")
        if not np.all(np.isfinite(gyro)) or np.abs(gyro).max() > MAX_RATE:
            problems.append("angular velocity not finite or implausible")
    return Check(not problems, f"{topic.name} values", "; ".join(problems) or "plausible")


def check_graph(duration_s: float) -> list[Check]:
    """Listen for ``duration_s`` and check the graph (rclpy initialised here)."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    rclpy.init(args=[])
    node = Node("monopod_contract_check")
    executor = EventsExecutor()
    executor.add_node(node)
    watched = (*topics.SENSOR_TOPICS, topics.STRIDE_COMMAND)
    received: dict[str, list] = {t.name: [] for t in watched}
    arrival: dict[str, list] = {t.name: [] for t in watched}
    try:
        for topic in watched:
            qos = dataclasses.replace(topic.qos, depth=max(topic.qos.depth, RECEIVE_DEPTH))

            def on_message(msg, name=topic.name):
                received[name].append(msg)
                arrival[name].append(time.monotonic())
            node.create_subscription(topic.msg_class(), topic.name, on_message, qos.profile())
        end = time.monotonic() + DISCOVERY_S + duration_s
        while time.monotonic() < end and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
        return _endpoint_checks(node, received) + _stream_checks(received, arrival)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


def _run(args: argparse.Namespace) -> int:
    if not args.duration > 0:
        raise UsageError(f"--duration must be > 0, got {args.duration}")
    checks = check_graph(args.duration)
    for c in checks:
        print(c.line())
    failed = sum(not c.ok for c in checks)
    print(f"contract check: {len(checks) - failed} passed, {failed} failed")
    return 1 if failed else 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``contract check``."""
    p = sub.add_parser("contract", help="check a running graph against the ROS 2 contract")
    p.add_argument("action", choices=["check"])
    p.add_argument("--duration", type=float, default=3.0,
                   help="seconds to listen to the sensor topics (default %(default)s)")
    p.set_defaults(func=_run)
