"""Polled raw subscriptions (``monopod_msgs_py.polled``) and the node loop that takes them
(``node_main.spin``): every message once, in order, a bounded batch a poll, and a node slower
than its stream still runs its timers (the heartbeat the supervisor watches)."""
from __future__ import annotations

import itertools
import os
import subprocess
import sys
import textwrap

from monopod_bringup import launch

_BASE = int(os.environ.get("MONOPOD_GRAPH_DOMAIN_BASE", "40"))
_DOMAINS = itertools.cycle(range(_BASE + 25, _BASE + 30))

PROBE = textwrap.dedent('''
    import json, signal, sys, time
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import QoSProfile
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String
    from monopod_msgs_py import node_main, stop_signals
    from monopod_msgs_py.polled import PolledSubscriptions, TAKE_LIMIT

    N, SLOW_S = 450, 0.004
    rclpy.init()
    node = rclpy.create_node("polled_probe")
    node.polled = PolledSubscriptions(node)
    got = []
    qos = QoSProfile(depth=1000)
    def handler(data):
        got.append(deserialize_message(data, String).data)
        if mode == "slow":
            time.sleep(SLOW_S)            # slower than the stream: always behind
            if len(got) == N:
                stop_signals.record(signal.SIGTERM)
    mode = sys.argv[1]
    sub = node.polled.add(String, "/probe/stream", handler, qos)
    pub = node.create_publisher(String, "/probe/stream", qos)
    deadline = time.monotonic() + 10
    while sub.get_publisher_count() < 1 and time.monotonic() < deadline:
        time.sleep(0.01)
    for i in range(N):
        pub.publish(String(data=str(i)))
    time.sleep(0.3)
    report = {"publishers": sub.get_publisher_count()}
    if mode == "batches":
        sizes = []
        while (n := node.polled.take_all()):
            sizes.append(n)
        report.update(sizes=sizes, limit=TAKE_LIMIT)
    else:
        beats = []
        node.create_timer(0.05, lambda: beats.append(time.monotonic()))
        executor = EventsExecutor()
        executor.add_node(node)
        t0 = time.monotonic()
        node_main.spin(node, executor)
        report.update(beats=len(beats), wall_s=time.monotonic() - t0)
        executor.shutdown()
    report["got"] = got
    node.polled.destroy()
    node.destroy_node()
    print(json.dumps(report))
''')


def _probe(tmp_path, mode: str) -> dict:
    import json
    env = launch.graph_env(next(_DOMAINS), tmp_path)
    result = subprocess.run([sys.executable, "-c", PROBE, mode], env=env,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_every_message_once_in_order_in_bounded_batches(tmp_path):
    report = _probe(tmp_path, "batches")
    assert report["publishers"] == 1
    assert report["got"] == [str(i) for i in range(450)]
    assert max(report["sizes"]) == report["limit"]          # a backlog takes several polls
    assert sum(report["sizes"]) == 450


def test_a_node_behind_its_stream_still_runs_its_timers(tmp_path):
    """450 messages at 4 ms each: ~1.8 s always behind; a 50 ms timer must keep firing (the
    supervisor's heartbeat is such a timer)."""
    report = _probe(tmp_path, "slow")
    assert report["got"] == [str(i) for i in range(450)]
    assert report["wall_s"] > 1.5
    assert report["beats"] >= 4, report


def test_a_loop_beats_the_heartbeat_once_a_period(tmp_path):
    """Tick loops and polled nodes beat from their loop (a loop that turns is slow, not hung)."""
    from types import SimpleNamespace
    from monopod_msgs_py.node_main import HEARTBEAT_PERIOD_S, LoopBeat
    path = tmp_path / "monopod_sim"
    path.touch()
    beat = LoopBeat(SimpleNamespace(heartbeat_path=path))
    period_ns = round(HEARTBEAT_PERIOD_S * 1e9)
    for now_ns, beats in ((0, True), (period_ns - 1, False), (period_ns, True)):
        os.utime(path, (0, 0))
        beat(now_ns)
        assert (path.stat().st_mtime > 0) is beats, now_ns
    LoopBeat(SimpleNamespace())(0)          # a node without a heartbeat: nothing to do
