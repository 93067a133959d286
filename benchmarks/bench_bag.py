"""Bag recording throughput: BagWriter with pre-serialized bytes, the recorder node's
per-message work (stamp read from the CDR + write), and serialize + write.

Prints messages per second for sensor-tick traffic (WrenchStamped, JointState, Imu in turn),
the shape the recorder sees at the 1 kHz tick rate. Target: >= 50k msg/s raw write.
``benchmarks/bench_replay.py`` reuses :func:`recording_rates`.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rclpy.serialization import serialize_message  # noqa: E402

from monopod_msgs_py import convert, topics  # noqa: E402
from monopod_bag import BagReader, BagWriter  # noqa: E402
from monopod_msgs_py.cdr import stamp_ns  # noqa: E402

N_TICKS = 20_000


def _ticks() -> list[tuple]:
    rng = np.random.default_rng(0)
    out = []
    for k in range(N_TICKS):
        row = rng.normal(size=10)
        row[0] = k / 1000.0
        out.append((convert.seconds_to_ns(row[0]), convert.tick_to_msgs(row, (1.0, 2.0))))
    return out


def _bench(bag_dir: Path, ticks: list[tuple], mode: str) -> float:
    names = [t.name for t in topics.SENSOR_TOPICS]
    payload = [(ns, [serialize_message(m) for m in msgs]) for ns, msgs in ticks]
    start = time.perf_counter()
    with BagWriter(bag_dir) as bag:
        for t in topics.SENSOR_TOPICS:
            bag.add_topic(t.name, t.ros_type, t.qos)
        if mode == "serialize":
            for ns, msgs in ticks:
                for name, msg in zip(names, msgs):
                    bag.write(name, serialize_message(msg), ns)
        elif mode == "recorder":
            # What BagRecorder's callback does per message: receive time, header stamp.
            for _, datas in payload:
                for name, data in zip(names, datas):
                    bag.write(name, data, time.time_ns(), stamp_ns(data))
        else:
            for ns, datas in payload:
                for name, data in zip(names, datas):
                    bag.write(name, data, ns)
    elapsed = time.perf_counter() - start
    with BagReader(bag_dir) as reader:
        assert reader.message_count == 3 * len(ticks)
    return 3 * len(ticks) / elapsed


def recording_rates() -> dict[str, float]:
    """Messages per second writing sensor ticks to disk: ``raw`` (pre-serialized bytes),
    ``recorder`` (plus the recorder node's stamp read) and ``serialize`` (plus rclpy
    serialization); ``bytes_per_msg`` on disk."""
    ticks = _ticks()
    with tempfile.TemporaryDirectory() as tmp:
        rates = {mode: _bench(Path(tmp) / mode, ticks, mode)
                 for mode in ("raw", "recorder", "serialize")}
        rates["bytes_per_msg"] = (Path(tmp) / "raw" / "raw_0.mcap").stat().st_size / 3 / N_TICKS
    return rates


def main() -> int:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    rates = recording_rates()
    print(f"bag write, pre-serialized bytes: {rates['raw']:,.0f} msg/s "
          f"({3 * N_TICKS} msgs, {rates['bytes_per_msg']:.0f} B/msg on disk)")
    print(f"bag write, recorder path:        {rates['recorder']:,.0f} msg/s")
    print(f"bag write, serialize + write:    {rates['serialize']:,.0f} msg/s")
    print(f"target >= 50,000 msg/s raw write: {'met' if rates['raw'] >= 50_000 else 'MISSED'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
