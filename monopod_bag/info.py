"""``monopod bag info``: a bag's files, size, time span and topics, like ``ros2 bag info``."""
from __future__ import annotations

import time
from pathlib import Path

from monopod_bag.reader import BagError, BagReader


def _stamp(ns: int) -> str:
    sec, nsec = divmod(ns, 1_000_000_000)
    return f"{time.strftime('%b %d %Y %H:%M:%S', time.gmtime(sec))}.{nsec:09d} ({sec}.{nsec:09d})"


def _size(n: int) -> str:
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.1f} {unit}" if unit != "B" else f"{n} B"
        n /= 1024
    raise AssertionError("unreachable")


def bag_info(bag: str | Path) -> str:
    """Human-readable summary of a bag (raises BagError)."""
    with BagReader(bag) as reader:
        reader.verify()  # every chunk CRC, data and summary CRCs: damage is exit 2, not a listing
        topics = sorted(reader.topics.values(), key=lambda t: t.name)
        duration = (reader.end_ns - reader.start_ns) / 1e9 if reader.message_count else 0.0
        lines = [
            f"Files:             {', '.join(p.name for p in reader.paths)}",
            f"Bag size:          {_size(reader.size_bytes)}",
            "Storage id:        mcap",
            f"Duration:          {duration:.9f}s",
            f"Start:             {_stamp(reader.start_ns)}",
            f"End:               {_stamp(reader.end_ns)}",
            f"Messages:          {reader.message_count}",
        ]
        width = max((len(t.name) for t in topics), default=0)
        for i, t in enumerate(topics):
            label = "Topic information: " if i == 0 else " " * 19
            lines.append(f"{label}Topic: {t.name:<{width}} | Type: {t.ros_type} | "
                         f"Count: {t.message_count} | Serialization Format: cdr")
        return "\n".join(lines)
