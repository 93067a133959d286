"""Player node: republishes a bag with its original timing (scaled by ``rate``).

Messages go out as the stored CDR bytes (no decoding), in log-time order, each topic with the
contract's QoS (or the QoS stored in the bag for other topics). With ``clock`` the player
publishes ``/clock`` = bag log time (like ``ros2 bag play --clock``) and skips a recorded
``/clock`` topic, so there is one time source.
"""
from __future__ import annotations

import argparse
import sys
import time

import rclpy
from rclpy.duration import Duration
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile

from monopod_msgs_py import topics as contract
from monopod_msgs_py.convert import ns_to_time
from monopod_tools.bag import BagError, BagReader
from monopod_tools.bag.reader import message_class

_ACK_TIMEOUT_S = 5.0


def _qos(info) -> QoSProfile:
    if info.name in contract.BY_NAME:
        return contract.BY_NAME[info.name].qos.profile()
    if info.qos:
        q = info.qos[0]
        return contract.QosSpec(reliability=q["reliability"], durability=q["durability"],
                                history=q["history"], depth=max(1, q["depth"])).profile()
    return contract.DIAGNOSTIC_QOS.profile()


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
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("monopod_player", **kwargs)

        def param(name, default, description):
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=description)).value

        self.reader = BagReader(param("bag", "", "bag directory or .mcap file"))
        self.rate = param("rate", 1.0, "playback speed factor (> 0)")
        self.clock = param("clock", False, "publish /clock from the bag's log times")
        self.clock_period_ns = int(1e9 / param("clock_rate_hz", 100.0, "/clock rate [Hz]"))
        self.loop = param("loop", False, "start over at the end of the bag")
        wanted = param("topics", Parameter.Type.STRING_ARRAY, "topics to play (default: all)") or []
        self.min_subscribers = param("wait_for_subscribers", 0,
                                     "matched subscriptions to wait for per topic")
        wait_topics = param("wait_for_topics", Parameter.Type.STRING_ARRAY,
                            "topics to wait on (default: all played)") or []
        if not self.rate > 0.0:
            raise BagError(f"rate must be > 0, got {self.rate}")
        available = self.reader.topics
        self.topics = list(wanted) or sorted(n for n, t in available.items() if t.message_count)
        missing = [t for t in self.topics if t not in available]
        if missing:
            raise BagError(f"{self.reader.path}: no topic {', '.join(missing)} in the bag")
        if self.clock:
            self.topics = [t for t in self.topics if t != contract.CLOCK.name]
            self.clock_pub = self.create_publisher(contract.CLOCK.msg_class(),
                                                   contract.CLOCK.name,
                                                   contract.CLOCK.qos.profile())
        self.pubs = {name: self.create_publisher(message_class(available[name].ros_type), name,
                                                 _qos(available[name]))
                     for name in self.topics}
        self.wait_topics = list(wait_topics) or self.topics
        unknown = [t for t in self.wait_topics if t not in self.pubs]
        if unknown:
            raise BagError(f"wait_for_topics {', '.join(unknown)} are not played")

    def wait_for_subscribers(self) -> bool:
        """Block until the subscriber counts are met; False if shut down meanwhile."""
        if self.min_subscribers <= 0:
            return True
        self.get_logger().info(f"waiting for {self.min_subscribers} subscriber(s) on "
                               f"{', '.join(self.wait_topics)}")
        while rclpy.ok():
            if all(self.pubs[t].get_subscription_count() >= self.min_subscribers
                   for t in self.wait_topics):
                return True
            time.sleep(0.01)
        return False

    def play(self) -> int:
        """Publish the bag (repeatedly with ``loop``); returns the number of messages sent."""
        sent = 0
        while rclpy.ok():
            sent += self._play_once()
            if not self.loop:
                break
        for pub in self.pubs.values():
            pub.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT_S))
        return sent

    def _play_once(self) -> int:
        start_log = self.reader.start_ns
        start_wall = time.monotonic_ns()
        next_clock = start_log
        sent = 0
        for m in self.reader.raw_messages(self.topics):
            due = start_wall + (m.log_time_ns - start_log) / self.rate
            delay = (due - time.monotonic_ns()) / 1e9
            if delay > 0:
                time.sleep(delay)
            if not rclpy.ok():
                break
            if self.clock and m.log_time_ns >= next_clock:
                self.clock_pub.publish(contract.CLOCK.msg_class()(clock=ns_to_time(m.log_time_ns)))
                next_clock = m.log_time_ns + self.clock_period_ns
            self.pubs[m.topic].publish(m.data)
            sent += 1
        return sent


def _run(args: list[str] | None, overrides: list[Parameter]) -> int:
    rclpy.init(args=args)
    node = None
    try:
        node = BagPlayer(parameter_overrides=overrides)
        if node.wait_for_subscribers():
            sent = node.play()
            node.get_logger().info(f"played {sent} messages")
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.reader.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def play_main(argv: list[str] | None = None) -> int:
    """Command line ``monopod play BAG [--rate R] [--clock] [--loop] ...``; exit 2 on bad input."""
    parser = argparse.ArgumentParser(prog="monopod play", description="Play a rosbag2 bag.")
    parser.add_argument("bag", help="bag directory or .mcap file")
    parser.add_argument("--rate", type=float, default=1.0, help="speed factor (default 1)")
    parser.add_argument("--clock", action="store_true", help="publish /clock from the bag")
    parser.add_argument("--loop", action="store_true", help="repeat forever")
    parser.add_argument("--topics", nargs="+", default=[], help="topics to play")
    parser.add_argument("--wait-for-subscribers", type=int, default=0, metavar="N",
                        help="wait for N matched subscriptions per topic before starting")
    parser.add_argument("--wait-for-topics", nargs="+", default=[],
                        help="topics to wait on (default: all played)")
    args = parser.parse_args(argv)
    if not args.rate > 0:
        print(f"error: --rate must be > 0, got {args.rate}", file=sys.stderr)
        return 2
    overrides = [Parameter("bag", value=args.bag), Parameter("rate", value=args.rate),
                 Parameter("clock", value=args.clock), Parameter("loop", value=args.loop),
                 Parameter("wait_for_subscribers", value=args.wait_for_subscribers)]
    if args.topics:
        overrides.append(Parameter("topics", value=args.topics))
    if args.wait_for_topics:
        overrides.append(Parameter("wait_for_topics", value=args.wait_for_topics))
    return _run(None, overrides)


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_play``: ROS arguments only (``--ros-args -p bag:=...``)."""
    return _run(sys.argv if args is None else args, [])


if __name__ == "__main__":
    sys.exit(main())
