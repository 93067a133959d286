"""The node graph with 1 kHz sensors, simulator and controller in separate processes.

* lockstep: simulated seconds per wall second of fig4-mars-rough (target >= 1.5x real time);
* realtime: a probe process receives the sensor ticks and measures the fraction of periods
  kept (tick received within 1 ms of its slot's neighbour), dropped ticks (stamp gaps) and
  the p99 period jitter (target >= 99.9 %, no drop, p99 < 1 ms);

each with the EventsExecutor and the SingleThreadedExecutor in both nodes.
Run: ``python benchmarks/bench_graph.py`` (domains 50..59; loopback DDS).
"""
from __future__ import annotations

import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from monopod_msgs_py import topics
from monopod_sim import scenario
from monopod_bringup import launch

LOCKSTEP_S = 10.0
REALTIME_S = 10.0
DOMAIN_BASE = int(os.environ.get("MONOPOD_BENCH_DOMAIN_BASE", "50"))
PROBE = r'''
import sys, time, dataclasses, numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from sensor_msgs.msg import Imu
from monopod_msgs_py import convert, topics
rclpy.init(args=[]); node = Node("bench_probe"); got = []
qos = dataclasses.replace(topics.SENSOR_QOS, depth=1000).profile()
node.create_subscription(Imu, topics.IMU.name,
    lambda m: got.append((time.monotonic_ns(), convert.time_to_ns(m.header.stamp))), qos)
# the simulator starts once every sensor topic has its subscribers: take part in all three
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState
node.create_subscription(WrenchStamped, topics.FOOT_FORCE.name, lambda m: None, qos)
node.create_subscription(JointState, topics.JOINT_STATES.name, lambda m: None, qos)
ex = EventsExecutor(); ex.add_node(node); end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end: ex.spin_once(timeout_sec=0.05)
np.save(sys.argv[2], np.array(got, dtype=np.int64))
ex.shutdown(); node.destroy_node(); rclpy.try_shutdown()
'''


def _graph(tmp: Path, mode: str, duration: float, executor: str, domain: int,
           probe_s: float = 0.0) -> tuple[str, Path | None]:
    sc = scenario.load("fig4-mars-rough").replace(duration_s=duration)
    files = launch.write_params(sc, tmp, mode, record=False, executor=executor,
                                wait_for_subscribers=2 if probe_s else 1)
    text = files.control_params.read_text().replace("ros__parameters:\n",
                                                    f"ros__parameters:\n    executor: {executor}\n")
    files.control_params.write_text(text)
    env = launch.graph_env(domain, tmp)
    probe, out = None, tmp / "probe.npy"
    if probe_s:
        probe = subprocess.Popen([sys.executable, "-c", PROBE, str(probe_s), str(out)], env=env)
    graph = launch.Graph(files, env)
    log = tmp / "graph.log"
    with log.open("w") as f:
        graph.start(record=False, stdout=f, stderr=subprocess.STDOUT)
    try:
        graph.wait(duration * 10 + 120)
    finally:
        graph.stop()
        if probe is not None:
            probe.wait(probe_s + 60)
    return log.read_text(), out if probe_s else None


def lockstep(executor: str, domain: int) -> float:
    with tempfile.TemporaryDirectory() as tmp:
        text, _ = _graph(Path(tmp), "lockstep", LOCKSTEP_S, executor, domain)
    m = re.search(r"\(([\d.]+)x real time\)", text)
    return float(m.group(1)) if m else float("nan")


def realtime(executor: str, domain: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        text, out = _graph(Path(tmp), "realtime", REALTIME_S, executor, domain,
                           probe_s=REALTIME_S + 15.0)
        got = np.load(out).reshape(-1, 2)
    if len(got) < 2:
        return {"kept_pct": float("nan"), "dropped": -1, "received": len(got),
                "p99_jitter_ms": float("nan"), "max_jitter_ms": float("nan")}
    late = re.search(r"(\d+) of (\d+) ticks late", text)
    recv, stamp = got[:, 0], got[:, 1]
    period = round(1e9 / topics.SENSOR_RATE_HZ)
    dropped = int(np.sum(np.diff(stamp) // period - 1))
    jitter = np.abs(np.diff(recv) - period) / 1e6
    return {"kept_pct": 100.0 * (1 - int(late.group(1)) / int(late.group(2))) if late else
            float("nan"), "dropped": dropped, "received": len(got),
            "p99_jitter_ms": float(np.percentile(jitter, 99)),
            "max_jitter_ms": float(jitter.max())}


def main() -> int:
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for i, executor in enumerate(("events", "single_threaded")):
        speed = lockstep(executor, DOMAIN_BASE + 2 * i)
        print(f"lockstep  {executor:16s} {speed:.2f}x real time (target >= 1.5)", flush=True)
        rt = realtime(executor, DOMAIN_BASE + 2 * i + 1)
        print(f"realtime  {executor:16s} periods kept {rt['kept_pct']:.2f}% (target >= 99.9), "
              f"dropped {rt['dropped']} of {rt['received']}, period jitter p99 "
              f"{rt['p99_jitter_ms']:.3f} ms (target < 1), max {rt['max_jitter_ms']:.2f} ms",
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
