"""Player node: republishes a bag with its original timing (scaled by ``rate``).

Messages go out as the stored CDR bytes (no decoding), in log-time order, each topic with the
contract's QoS (or the QoS stored in the bag for other topics). With ``clock`` the player
publishes ``/clock`` = bag log time (like ``ros2 bag play --clock``) and skips a recorded
``/clock`` topic, so there is one time source.

With ``lockstep`` the player plays the driver side of a recorded run to a live controller, as
the lockstep simulator does: it publishes the sensor topics in stamp order as fast as the
controller takes them and, after each recorded decision tick (the stamps of the bag's stride
commands), waits for the live controller's command stamped with that tick before going on.
The controller then sees exactly the recorded stream whatever the machine's load, so its
commands can be compared with the recorded ones (``test/test_replay.py``).
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import math
import sys
import time

from rclpy.duration import Duration
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from monopod_msgs_py import topics as contract
from monopod_msgs_py.convert import ns_to_time, time_to_ns
from monopod_bag import BagError, BagReader
from monopod_msgs_py.cdr import stamp_ns
from monopod_bag.reader import message_class
from monopod_bag.rosbag2_meta import playback_qos
from monopod_msgs_py.node_main import run_node, running
from monopod_msgs_py.node_params import ParamError, console_main, declare

_ACK_TIMEOUT_S = 5.0
# Sleeps toward a message's time are cut into slices this long, each followed by a check for
# a stop signal: the player ends within about this of SIGINT / SIGTERM whatever it waits for.
_SLEEP_SLICE_S = 0.05
MAX_GAP_S = 86_400.0
"""A pause in log time longer than this (a day) is refused unless ``skip_gaps``: a bag whose
stamps jump by years (a wall-clock topic among sim-time ones) would otherwise be played as a
sleep of years."""
_SENSOR_NAMES = [t.name for t in contract.SENSOR_TOPICS]


def _qos(info) -> QoSProfile:
    if info.name in contract.BY_NAME:
        topic = contract.BY_NAME[info.name]
        if topic.direction is contract.Direction.SENSOR:
            # Deeper writer history than the contract's, as the simulator's (topics.py).
            return dataclasses.replace(topic.qos, depth=contract.SENSOR_WRITER_DEPTH).profile()
        return topic.qos.profile()
    # Bags from rosbag2 or other recorders: the QoS their publishers offered, in whichever
    # form the bag's version stores it (rmw integers up to v8, names from v9).
    return playback_qos(info.qos, contract.DIAGNOSTIC_QOS).profile()


def _message_class(info) -> type:
    try:
        return message_class(info.ros_type)
    except BagError as exc:
        raise BagError(f"topic {info.name}: {exc}; leave it out with --topics") from None


class BagPlayer(Node):
    """Publishes one bag.

    Parameters (ROS)
    ----------------
    bag : str
        Bag directory or ``.mcap`` file.
    rate : float
        Playback speed factor (> 0; 2.0 = twice as fast).
    clock : bool
        Publish ``/clock`` from the bag's log times.
    clock_rate_hz : float
        ``/clock`` publishing rate in bag time.
    loop : bool
        Start over at the end.
    topics : list of str
        Topics to play (default: every topic with messages).
    wait_for_subscribers : int
        Before starting, wait until each topic of ``wait_for_topics`` has at least this many
        matched subscriptions (0 = do not wait).
    wait_for_topics : list of str
        Topics to wait on (empty = every played topic).
    lockstep : bool
        Play the sensor topics (all, or those of ``topics``) to a live controller, waiting for its command at each recorded
        decision tick (module docstring); ``rate`` and ``clock`` do not apply.
    lockstep_timeout_s : float
        Wall time to wait for one command before going on without it (with an error).
    skip_gaps : bool
        Play pauses in log time longer than :data:`MAX_GAP_S` as no pause at all (default:
        such a bag is refused).
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("monopod_player", **kwargs)

        finite = math.isfinite
        self.rate = declare(self, "rate", 1.0, "playback speed factor (> 0)", float,
                            lambda v: v > 0 and finite(v), "> 0")
        self.clock = declare(self, "clock", False, "publish /clock from the bag's log times",
                             bool)
        clock_rate = declare(self, "clock_rate_hz", 100.0, "/clock rate [Hz]", float,
                             lambda v: 0 < v <= 1e6, "in (0, 1e6] Hz")
        self.clock_period_ns = int(1e9 / clock_rate)
        self.loop = declare(self, "loop", False, "start over at the end of the bag", bool)
        wanted = declare(self, "topics", None, "topics to play (default: all)", list)
        self.min_subscribers = declare(self, "wait_for_subscribers", 0,
                                       "matched subscriptions to wait for per topic", int,
                                       lambda v: v >= 0, ">= 0")
        wait_topics = declare(self, "wait_for_topics", None,
                              "topics to wait on (default: all played)", list)
        self.lockstep = declare(self, "lockstep", False,
                                "play sensor topics, waiting for the controller at decisions",
                                bool)
        self.lockstep_timeout_s = declare(self, "lockstep_timeout_s", 10.0,
                                          "lockstep: wall time to wait for a command [s]",
                                          float, lambda v: 0 < v < 1e6, "in (0, 1e6) s")
        self.skip_gaps = declare(self, "skip_gaps", False,
                                 f"play log-time pauses over {MAX_GAP_S:g} s as none", bool)
        bag = declare(self, "bag", "", "bag directory or .mcap file", str,
                      lambda v: bool(v.strip()), "(a bag directory or .mcap file)")
        # Opened last: every parameter is checked before any file is touched.
        self.reader = BagReader(bag)
        available = self.reader.topics
        if self.lockstep:
            self._check_lockstep(list(wanted), available)
            wanted = wanted or _SENSOR_NAMES
        self.topics = list(wanted) or sorted(n for n, t in available.items() if t.message_count)
        missing = [t for t in self.topics if t not in available]
        if missing:
            raise BagError(f"{self.reader.path}: no topic {', '.join(missing)} in the bag")
        if self.clock:
            self.topics = [t for t in self.topics if t != contract.CLOCK.name]
            self.clock_pub = self.create_publisher(contract.CLOCK.msg_class(),
                                                   contract.CLOCK.name,
                                                   contract.CLOCK.qos.profile())
        self.pubs = {name: self.create_publisher(_message_class(available[name]), name,
                                                 _qos(available[name]))
                     for name in self.topics}
        self.wait_topics = list(wait_topics) or self.topics
        unknown = [t for t in self.wait_topics if t not in self.pubs]
        if unknown:
            raise BagError(f"wait_for_topics {', '.join(unknown)} are not played")
        if not self.lockstep and not self.skip_gaps:
            self._refuse_gaps()
        self.commands_received: set[int] = set()   # stamps of live commands (lockstep)
        self.missed_commands = 0
        if self.lockstep:
            self.create_subscription(contract.STRIDE_COMMAND.msg_class(),
                                     contract.STRIDE_COMMAND.name, self._on_command,
                                     contract.STRIDE_COMMAND.qos.profile())

    def _check_lockstep(self, wanted: list[str], available: dict) -> None:
        if self.clock or self.loop:
            raise BagError("lockstep replays a run once without /clock; drop clock and loop")
        missing = [n for n in _SENSOR_NAMES + [contract.STRIDE_COMMAND.name]
                   if not available.get(n) or not available[n].message_count]
        if missing:
            raise BagError(f"{self.reader.path}: lockstep needs recorded "
                           f"{', '.join(missing)}")
        # Only the driver's side, ordered by header stamp; the stride commands are what the
        # live controller publishes.
        extra = sorted(set(wanted) - set(_SENSOR_NAMES))
        if extra:
            raise BagError(f"lockstep plays only the sensor topics, not {', '.join(extra)}")

    def _refuse_gaps(self) -> None:
        """BagError naming the first pause in log time over :data:`MAX_GAP_S`."""
        last = None
        for i, m in enumerate(self.reader.raw_messages(self.topics)):
            if i % 1000 == 0 and not running():
                return
            if last is not None and m.log_time_ns - last.log_time_ns > MAX_GAP_S * 1e9:
                gap_s = (m.log_time_ns - last.log_time_ns) / 1e9
                span = f"{gap_s / 31_557_600:.1f} years" if gap_s > 31_557_600 \
                    else f"{gap_s / 86_400:.1f} days"
                raise BagError(
                    f"{self.reader.path}: log time jumps by {span} from {last.topic} at "
                    f"+{(last.log_time_ns - self.reader.start_ns) / 1e9:.3f} s to {m.topic}; "
                    f"play with --skip-gaps (skip_gaps:=true) or leave {m.topic} out with "
                    f"--topics")
            last = m

    def _on_command(self, msg) -> None:
        self.commands_received.add(time_to_ns(msg.header.stamp))

    def wait_for_subscribers(self) -> bool:
        """Block until the subscriber counts are met; False if shut down meanwhile."""
        if self.min_subscribers <= 0:
            return True
        self.get_logger().info(f"waiting for {self.min_subscribers} subscriber(s) on "
                               f"{', '.join(self.wait_topics)}")
        while running():
            if all(self.pubs[t].get_subscription_count() >= self.min_subscribers
                   for t in self.wait_topics):
                return True
            time.sleep(0.01)
        return False

    def play(self) -> int:
        """Publish the bag (repeatedly with ``loop``); returns the number of messages sent."""
        sent = 0
        while running():
            sent += self._play_lockstep() if self.lockstep else self._play_once()
            if not self.loop:
                break
        if running():       # stopped: no waiting for late subscribers
            for pub in self.pubs.values():
                pub.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT_S))
        return sent

    def _play_once(self) -> int:
        start_log = self.reader.start_ns
        start_wall = time.monotonic_ns()
        next_clock = start_log
        skipped = 0            # log time of the gaps skipped so far [ns]
        previous = start_log
        sent = 0
        for m in self.reader.raw_messages(self.topics):
            if m.log_time_ns - previous > MAX_GAP_S * 1e9:     # only with skip_gaps
                skipped += m.log_time_ns - previous
            previous = m.log_time_ns
            due = start_wall + (m.log_time_ns - skipped - start_log) / self.rate
            while running() and (delay := (due - time.monotonic_ns()) / 1e9) > 0:
                time.sleep(min(delay, _SLEEP_SLICE_S))
            if not running():
                break
            if self.clock and m.log_time_ns >= next_clock:
                self.clock_pub.publish(contract.CLOCK.msg_class()(clock=ns_to_time(m.log_time_ns)))
                next_clock = m.log_time_ns + self.clock_period_ns
            self.pubs[m.topic].publish(m.data)
            sent += 1
        return sent


    def _await_command(self, executor: Executor, ns: int) -> None:
        deadline = time.monotonic() + self.lockstep_timeout_s
        while ns not in self.commands_received and running():
            if time.monotonic() > deadline:
                self.missed_commands += 1
                self.get_logger().error(f"no stride command for the decision tick "
                                        f"t={ns / 1e9:.3f} s within {self.lockstep_timeout_s:g} "
                                        "s; going on without it")
                return
            executor.spin_once(timeout_sec=0.01)

    def _play_lockstep(self) -> int:
        decisions = sorted(stamp_ns(m.data) for m in
                           self.reader.raw_messages([contract.STRIDE_COMMAND.name]))
        # Stamp order, not log order: a tick's three messages must all be out before the
        # player waits for the command of that tick.
        messages = sorted(self.reader.raw_messages(self.topics, log_time_order=False),
                          key=lambda m: stamp_ns(m.data))
        executor = SingleThreadedExecutor()
        executor.add_node(self)
        sent = 0
        try:
            pending = iter(decisions)
            next_decision = next(pending, None)
            for m in messages:
                ns = stamp_ns(m.data)
                while next_decision is not None and ns > next_decision:
                    self._await_command(executor, next_decision)
                    next_decision = next(pending, None)
                if not running():
                    break
                self.pubs[m.topic].publish(m.data)
                sent += 1
            # The last tick played may itself be a decision tick.
            last = stamp_ns(messages[-1].data) if messages else -1
            while next_decision is not None and next_decision <= last and running():
                self._await_command(executor, next_decision)
                next_decision = next(pending, None)
        finally:
            executor.remove_node(self)
            executor.shutdown()
        return sent


def _play(node: BagPlayer, _executor: None) -> int:
    if node.wait_for_subscribers():
        node.get_logger().info(f"playing {len(node.topics)} topics of {node.reader.path}")
        sent = node.play()
        node.get_logger().info(f"played {sent} messages"
                               + (f", {node.missed_commands} commands missed"
                                  if node.lockstep else ""))
    return 0


def _close(node: BagPlayer) -> None:
    if hasattr(node, "reader"):      # absent when a parameter was refused
        node.reader.close()


def run(args: list[str] | None, overrides: list[Parameter]) -> int:
    """Run the player with ROS arguments ``args`` and parameter ``overrides``; the exit code."""
    # No executor here: lockstep play spins its own while it waits for commands.
    return run_node(lambda: BagPlayer(parameter_overrides=overrides), label="error", args=args,
                    body=_play, executor=None, bad_input=(BagError, ParamError),
                    close=_close)


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_play``: ROS arguments only (``--ros-args -p bag:=...``)."""
    return console_main(args, "monopod_play", BagPlayer.__doc__ or "", lambda argv: run(argv, []))


if __name__ == "__main__":
    sys.exit(main())
