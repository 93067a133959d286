"""A Foxglove WebSocket server for ROS 2 topics (foxglove-sdk), without rclpy.

Each topic becomes a channel with message encoding ``cdr`` and a ``ros2msg`` schema named
``pkg/msg/Type`` holding the full concatenated ``.msg`` text (as rosbag2 stores it in MCAP),
so the Foxglove app decodes the same bytes the ROS graph carries. The server advertises the
``time`` capability and broadcasts the newest log time, so a viewer runs on sim time.

Latched topics (transient local, e.g. ``/robot_description``) are sent again whenever a client
subscribes, since the protocol itself has no latching.

The server binds to 127.0.0.1 unless told otherwise (``host``); port 8765 is Foxglove's default.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass

import foxglove
from foxglove.websocket import Capability, ChannelView, Client

from monopod_msgs_py import msgdef

DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
SUBPROTOCOL = "foxglove.sdk.v1"   # what foxglove-sdk 0.30 accepts in the handshake


@dataclass
class _Latched:
    data: bytes
    log_time_ns: int


class _Listener:
    """Collects the topics clients subscribe to (called on the server's thread)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.subscribed: set[str] = set()
        self.fresh: set[str] = set()

    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        with self.lock:
            self.subscribed.add(channel.topic)
            self.fresh.add(channel.topic)

    def on_unsubscribe(self, client: Client, channel: ChannelView) -> None:
        return None


class LiveServer:
    """Serves ROS 2 CDR messages to Foxglove clients.

    Parameters
    ----------
    port : int
        TCP port (0 picks a free one; :attr:`port` tells which).
    host : str
        Interface to bind (default loopback only).
    name : str
        Server name shown by the Foxglove app.
    topics : list of (str, str, bool), optional
        Topics to advertise from the start: (topic, ``pkg/msg/Type``, latched). Channels
        made before the server starts are all in its first advertisement; a channel added
        while a client was subscribing was seen refused as unknown (foxglove-sdk 0.30), so
        that topic stayed empty in the viewer.
    """

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST,
                 name: str = "monopod",
                 topics: list[tuple[str, str, bool]] | None = None) -> None:
        self._context = foxglove.Context()
        self._listener = _Listener()
        self._channels: dict[str, foxglove.Channel] = {}
        self._latched: dict[str, _Latched | None] = {}
        self._time_ns = -1
        for topic, ros_type, latched in topics or ():
            self.add_topic(topic, ros_type, latched)
        self._server = foxglove.start_server(
            name=name, host=host, port=port, capabilities=[Capability.Time],
            server_listener=self._listener, context=self._context)

    @property
    def port(self) -> int:
        """The port the server listens on."""
        return self._server.port

    def add_topic(self, topic: str, ros_type: str, latched: bool = False,
                  definition: str | None = None) -> None:
        """Advertise a topic (idempotent).

        Parameters
        ----------
        topic, ros_type : str
            Topic name and interface name ``pkg/msg/Type``.
        latched : bool
            Re-send the newest message to every new subscriber.
        definition : str, optional
            Schema text; default the installed ``.msg`` files (:func:`msgdef.full_text`).
        """
        if topic in self._channels:
            return
        text = definition if definition is not None else msgdef.full_text(ros_type)
        schema = foxglove.Schema(name=ros_type, encoding="ros2msg", data=text.encode())
        self._channels[topic] = foxglove.Channel(topic, schema=schema, message_encoding="cdr",
                                                 context=self._context)
        if latched:
            self._latched[topic] = None

    @property
    def topics(self) -> list[str]:
        """Advertised topics."""
        return list(self._channels)

    def subscribed(self) -> set[str]:
        """Topics some client has subscribed to so far."""
        with self._listener.lock:
            return set(self._listener.subscribed)

    def log(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one CDR message (log time = its stamp, sim time on a simulator graph)."""
        self._resend_latched()
        if topic in self._latched:
            self._latched[topic] = _Latched(data, log_time_ns)
        self._channels[topic].log(data, log_time=log_time_ns)
        if log_time_ns > self._time_ns:
            self._time_ns = log_time_ns
            self._server.broadcast_time(log_time_ns)

    def _resend_latched(self) -> None:
        with self._listener.lock:
            fresh, self._listener.fresh = self._listener.fresh, set()
        for topic in fresh:
            held = self._latched.get(topic)
            if held is not None:
                self._channels[topic].log(held.data, log_time=held.log_time_ns)

    def poll(self) -> None:
        """Serve pending latched re-sends (call now and then when nothing is logged)."""
        self._resend_latched()

    def close(self) -> None:
        """Stop the server."""
        self._server.stop()
