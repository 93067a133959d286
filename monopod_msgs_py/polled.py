"""Raw subscriptions that the node's own loop takes in batches, outside any executor.

At 1 kHz every message counts. One reader process of the three sensor topics (3000 messages
a second, 2-core machine, 2026-12-17) cost: 0.24 of a core with EventsExecutor callbacks,
0.20 with a wait set and batched takes, 0.16 taking what has arrived once a millisecond.
Each message an executor holds a subscription for also costs an event in its queue. So the
1 kHz topics of the controller, viz node and recorder (sensor ticks, and ``/clock`` for the
recorder) are subscribed here: rcl subscriptions of the node like any other (they match the
same QoS, count for a publisher's ``get_subscription_count`` and show in the graph), which no
executor knows; :func:`monopod_msgs_py.node_main.spin` takes the queued messages once a
period and waits for the next poll in the executor (timers, low-rate topics). The low-rate
command topic of a tick loop (simulator, driver) stays an executor subscription, taken
directly each tick with :func:`monopod_msgs_py.rt_sched.take_messages`.

A message waits in the subscription's queue (its QoS depth) until it is taken, so a
subscriber polled every ``period`` adds at most one period to its latency and loses nothing
a callback would have got.
"""
from __future__ import annotations

from typing import Callable

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type

Handler = Callable[[bytes], None]
TAKE_LIMIT = 100
"""Messages taken from one subscription per poll at most (0.1 s of ticks at 1 kHz): a node
slower than its stream still gets back to its executor (timers, heartbeat) between polls,
and works off a backlog over the next polls."""


class PolledSubscription:
    """One raw (serialized) subscription of ``node``, taken by :meth:`take`.

    Parameters
    ----------
    node : rclpy.node.Node
        The node it belongs to (name remapping and the graph are the node's).
    msg_class : type
        The ROS message class (matched by type name).
    topic : str
        Topic name.
    handler : callable
        ``bytes -> None``, called with each serialized message in arrival order.
    qos : rclpy.qos.QoSProfile
        Its QoS (depth = how many messages wait between takes).
    """

    def __init__(self, node: Node, msg_class: type, topic: str, handler: Handler,
                 qos: QoSProfile) -> None:
        check_is_valid_msg_type(msg_class)          # loads the type support
        with node.handle:
            self._handle = _rclpy.Subscription(node.handle, msg_class, topic,
                                               qos.get_c_qos_profile())
        self.msg_class = msg_class
        self.topic = topic
        self.handler = handler

    def get_publisher_count(self) -> int:
        """Publishers matched on the topic (as ``rclpy.Subscription``'s)."""
        return self._handle.get_publisher_count()

    def take(self, limit: int = TAKE_LIMIT) -> int:
        """Hand the queued messages to the handler, at most ``limit``; how many."""
        n, handle, cls, handler = 0, self._handle, self.msg_class, self.handler
        with handle:
            while n < limit and (taken := handle.take_message(cls, True)) is not None:
                handler(taken[0])
                n += 1
        return n

    def destroy(self) -> None:
        """Release the subscription (before its node is destroyed)."""
        self._handle.destroy_when_not_in_use()


class PolledSubscriptions:
    """The polled subscriptions of one node (empty: the node has none)."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._subs: list[PolledSubscription] = []

    def add(self, msg_class: type, topic: str, handler: Handler,
            qos: QoSProfile) -> PolledSubscription:
        """Subscribe ``topic``; the new subscription."""
        sub = PolledSubscription(self._node, msg_class, topic, handler, qos)
        self._subs.append(sub)
        return sub

    def __len__(self) -> int:
        return len(self._subs)

    def take_all(self) -> int:
        """Take the queued messages of every subscription (at most :data:`TAKE_LIMIT` each),
        in the order they were added; how many."""
        return sum(sub.take() for sub in self._subs)

    def destroy(self) -> None:
        """Release every subscription."""
        for sub in self._subs:
            sub.destroy()
        self._subs.clear()
