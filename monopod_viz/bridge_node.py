"""ROS 2 graph -> Foxglove bridge: every contract topic, as received, over the Foxglove
WebSocket protocol (``monopod launch ... --foxglove``).

Subscribes to each topic of :data:`monopod_msgs_py.topics.ALL_TOPICS` with raw (CDR)
delivery and forwards the bytes unchanged with log time = header stamp
(:mod:`monopod_bag.log_time`), so Foxglove's timeline runs on sim time. Sensor topics are
read best effort (all but the latched, transient-local ones): a viewer must put no load of
acknowledgements on the graph, and a slow WebSocket client loses frames, not ticks of the
graph. Latched topics are re-sent to every new client.

Run: ``python -m monopod_viz.bridge_node --ros-args -p port:=8765`` (console script
``monopod_foxglove``).
"""
from __future__ import annotations

if __name__ == "__main__":
    # Run as a process: note SIGINT / SIGTERM before the heavy imports (start-up stops cleanly).
    from monopod_msgs_py import stop_signals
    stop_signals.install()

import dataclasses
import sys
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node

from monopod_msgs_py import topics
from monopod_msgs_py.node_main import EXIT_OK, run_node, running
from monopod_bag import log_time as bag_time
from monopod_viz.foxglove_live import DEFAULT_HOST, DEFAULT_PORT, LiveServer

NODE_NAME = "monopod_foxglove"


class FoxgloveBridge(Node):
    """See the module docstring.

    Parameters (ROS)
    ----------------
    port : int
        WebSocket port (8765; 0 = any free port, logged).
    host : str
        Interface to bind (127.0.0.1).
    topics : list of str
        Topics to serve (default every contract topic).
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        port = self.declare_parameter("port", DEFAULT_PORT, ParameterDescriptor(
            description="WebSocket port", read_only=True)).value
        host = self.declare_parameter("host", DEFAULT_HOST, ParameterDescriptor(
            description="interface to bind", read_only=True)).value
        names = self.declare_parameter("topics", [t.name for t in topics.ALL_TOPICS],
                                       ParameterDescriptor(description="topics to serve",
                                                           read_only=True)).value
        unknown = [n for n in names if n not in topics.BY_NAME]
        if unknown:
            raise ValueError(f"parameter topics: not contract topics: {', '.join(unknown)}")
        served = [topics.BY_NAME[name] for name in names]
        self.server = LiveServer(port=port, host=host, topics=[
            (t.name, t.ros_type, t.qos.durability == "transient_local") for t in served])
        self._latest = [0]
        for topic in served:
            qos = topic.qos
            if qos.durability != "transient_local":   # latched topics need reliable readers
                qos = dataclasses.replace(qos, reliability="best_effort")
            self.create_subscription(topic.msg_class(), topic.name, self._forwarder(topic),
                                     qos.profile(), raw=True)
        self.forwarded = 0
        self.get_logger().info(f"Foxglove WebSocket server on ws://{host}:{self.server.port} "
                               f"serving {len(names)} topics")

    def _forwarder(self, topic: topics.Topic):
        stamp_of = bag_time.stamp_reader(topic.msg_class())
        log = self.server.log
        latest = self._latest
        name = topic.name

        def forward(data: bytes) -> None:
            ns = stamp_of(data)
            if ns is None:
                ns = latest[0]
            elif ns > latest[0]:
                latest[0] = ns
            log(name, data, ns)
            self.forwarded += 1
        return forward


def _serve(node: FoxgloveBridge, executor) -> int:
    while running():
        executor.spin_once(timeout_sec=0.1)
        node.server.poll()
    return EXIT_OK


def main(args: list[str] | None = None) -> int:
    """Console script ``monopod_foxglove``: 0 on a clean stop, 2 on bad parameters (or a port
    in use)."""
    return run_node(FoxgloveBridge, label=NODE_NAME, args=sys.argv if args is None else args,
                    body=_serve, executor="events",
                    bad_input=(ValueError, OSError, RuntimeError),
                    close=lambda node: node.server.close())


if __name__ == "__main__":
    sys.exit(main())
