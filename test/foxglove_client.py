"""A minimal Foxglove WebSocket protocol client for tests (``websockets``, sync API).

Protocol (subprotocol foxglove.sdk.v1, the Foxglove WebSocket protocol): the server sends JSON text frames ``serverInfo`` and
``advertise`` (channels: id, topic, encoding, schemaName, schema, schemaEncoding); the
client sends ``subscribe`` with its own subscription ids; data arrives in binary frames
``0x01 | uint32 subscription id | uint64 log time | payload`` and server time in
``0x02 | uint64 timestamp``.
"""
from __future__ import annotations

import json
import struct
import time
from contextlib import contextmanager
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]   # the SDK server speaks the first
OP_MESSAGE_DATA, OP_TIME = 0x01, 0x02


@dataclass
class Received:
    channels: dict[int, dict] = field(default_factory=dict)     # by channel id
    messages: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)
    times: list[int] = field(default_factory=list)
    server_info: dict | None = None


def wait_connect(url: str, timeout_s: float):
    """Connect, retrying until the server is up."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=5)
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.2)


def collect(url: str, topics: list[str], connect_timeout_s: float, listen_s: float,
            want: dict[str, int] | None = None) -> Received:
    """Connect, subscribe to ``topics`` once advertised, gather messages for ``listen_s`` (or
    until ``want`` counts are reached)."""
    out = Received()
    subs: dict[int, str] = {}
    with wait_connect(url, connect_timeout_s) as ws:
        end = time.monotonic() + listen_s
        while time.monotonic() < end:
            try:
                frame = ws.recv(timeout=0.5)
            except TimeoutError:
                continue
            except ConnectionClosed:      # the graph ended and its bridge stopped
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    out.server_info = msg
                elif msg["op"] == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        out.channels[ch["id"]] = ch
                        if ch["topic"] in topics:
                            sub_id = len(subs) + 1
                            subs[sub_id] = ch["topic"]
                            new.append({"id": sub_id, "channelId": ch["id"]})
                    if new:
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            if frame[0] == OP_MESSAGE_DATA:
                sub_id, log_time = struct.unpack_from("<IQ", frame, 1)
                out.messages.setdefault(subs[sub_id], []).append((log_time, bytes(frame[13:])))
            elif frame[0] == OP_TIME:
                out.times.append(struct.unpack_from("<Q", frame, 1)[0])
            if want and all(len(out.messages.get(t, ())) >= n for t, n in want.items()):
                break
    return out


def free_port() -> int:
    """A TCP port free on loopback now."""
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def headless_server(scenario, hold_s: float = 1.0, join_s: float = 300.0,
                    port: int | None = None):
    """Serve a headless run live (``monopod run --foxglove``) in a thread, on ``port`` (default
    a free one); yields (port, done): ``done["result"]`` is the run's result once the block
    has ended."""
    import threading
    from monopod_viz import headless_live
    port = free_port() if port is None else port
    done: dict = {}
    thread = threading.Thread(target=lambda: done.update(result=headless_live.serve_run(
        scenario, port=port, speed=1.0, hold_s=hold_s)))
    thread.start()
    try:
        yield port, done
    finally:
        thread.join(join_s)
