"""Recorder node: subscribes to contract topics and writes a rosbag2 MCAP bag.

Messages are stored as received (raw CDR, no decoding), with ``log_time`` = the message's
header stamp (sim time on a simulator graph), read straight from the CDR bytes, so that viewers
(Foxglove's timeline, ``ros2 bag play``) show the signals of one instant together; arrays of
stamped messages (``MarkerArray``, ``TFMessage``) use their first element's stamp, messages
without any stamp (``/robot_description``) the newest stamp recorded so far. ``publish_time`` =
the recorder's wall-clock receive time (:mod:`monopod_viz.bag_time`).
The EventsExecutor cannot deliver rmw message info, hence no source timestamps. SIGINT / SIGTERM close the bag properly; after a SIGKILL the bag loses at most one open
chunk and :func:`monopod_tools.bag.recover` rebuilds it.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import rclpy
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from monopod_msgs_py import topics as contract
from monopod_tools.bag import BagError, BagWriter
from monopod_tools.bag.writer import DEFAULT_CHUNK_SIZE
from monopod_viz import bag_time


# Ten seconds of ticks: a recorder starved of CPU on a loaded machine fell more than a second
# behind a lockstep simulator and lost the samples its queue could not hold.
_RECORD_DEPTH = 10_000
class BagRecorder(Node):
    """Records a list of contract topics into one bag directory.

    Parameters (ROS)
    ----------------
    output : str
        Bag directory to create ("" = ``monopod_<UTC date-time>`` in the working directory).
    topics : list of str
        Topics to record (default: every topic of the contract, each with its contract QoS).
    chunk_size : int
        MCAP chunk size [bytes]; what a SIGKILL can lose.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__("monopod_recorder", **kwargs)
        output = self.declare_parameter(
            "output", "", ParameterDescriptor(description="bag directory to create")).value
        names = self.declare_parameter(
            "topics", [t.name for t in contract.ALL_TOPICS],
            ParameterDescriptor(description="topics to record (contract topics only)")).value
        chunk_size = self.declare_parameter(
            "chunk_size", DEFAULT_CHUNK_SIZE,
            ParameterDescriptor(description="MCAP chunk size in bytes")).value
        unknown = [n for n in names if n not in contract.BY_NAME]
        if unknown:
            raise BagError(f"cannot record {', '.join(unknown)}: not a contract topic "
                           f"(known: {', '.join(contract.BY_NAME)})")
        output = output or time.strftime("monopod_%Y%m%d-%H%M%S", time.gmtime())
        self.bag = BagWriter(output, chunk_size=chunk_size)
        self._latest_stamp = [0]   # newest header stamp so far [ns], for unstamped messages
        # Sensor topics last: the simulator starts once the recorder is on them, and the
        # earlier subscriptions (stride commands above all) have then had time to match.
        for name in sorted(names, key=lambda n: contract.BY_NAME[n].direction
                           is contract.Direction.SENSOR):
            topic = contract.BY_NAME[name]
            self.bag.add_topic(topic.name, topic.ros_type, topic.qos)
            # Same policies as the contract (so they match), but a deeper queue: the recorder
            # must not lose a burst that the controller would have consumed in time.
            qos = dataclasses.replace(topic.qos, depth=max(topic.qos.depth, _RECORD_DEPTH))
            self.create_subscription(topic.msg_class(), topic.name, self._writer_for(topic.name),
                                     qos.profile(), raw=True)
        self.get_logger().info(f"recording {len(names)} topics to {self.bag.path}")

    def _writer_for(self, name: str):
        write = self.bag.write
        clock = time.time_ns
        stamp_of = bag_time.stamp_reader(contract.BY_NAME[name].msg_class())
        latest = self._latest_stamp

        def on_message(data: bytes) -> None:
            ns = stamp_of(data)
            if ns is None:
                ns = latest[0]
            elif ns > latest[0]:
                latest[0] = ns
            write(name, data, ns, clock())
        return on_message

    def close(self) -> None:
        """Finish the bag (summary, metadata record, metadata.yaml)."""
        self.bag.close()
        self.get_logger().info(f"wrote {self.bag.message_count} messages to {self.bag.path}")


def _run(args: list[str] | None, overrides: list[Parameter]) -> int:
    rclpy.init(args=args)
    node = None
    executor = EventsExecutor()
    try:
        node = BagRecorder(parameter_overrides=overrides)
        executor.add_node(node)
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    finally:
        executor.shutdown()
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


def record_main(argv: list[str] | None = None) -> int:
    """Command line ``monopod record [-o BAG] [TOPIC ...]``; exit 0, or 2 on bad input."""
    parser = argparse.ArgumentParser(prog="monopod record",
                                     description="Record contract topics into a rosbag2 bag.")
    parser.add_argument("topics", nargs="*", help="topics (default: all contract topics)")
    parser.add_argument("-o", "--output", default="", help="bag directory to create")
    parser.add_argument("--chunk-size", type=int, default=DEFAULT_CHUNK_SIZE,
                        help="MCAP chunk size in bytes (default %(default)s)")
    args = parser.parse_args(argv)
    if args.chunk_size < 1:
        print("error: --chunk-size must be >= 1", file=sys.stderr)
        return 2
    overrides = [Parameter("output", value=args.output),
                 Parameter("chunk_size", value=args.chunk_size)]
    if args.topics:
        overrides.append(Parameter("topics", value=list(args.topics)))
    return _run(None, overrides)


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_record``: ROS arguments only (``--ros-args -p output:=...``)."""
    return _run(sys.argv if args is None else args, [])


if __name__ == "__main__":
    sys.exit(main())
