"""rosbag2-compatible MCAP bags without rosbag2: write, read, inspect, salvage.

Bags written here open with ``ros2 bag`` (Jazzy), ``rosbags`` and ``mcap``/``mcap_ros2``.

The names below are loaded on first use (PEP 562): importing the package is cheap and has no
side effects, so ``python -m monopod_bag.record_node`` reaches the node module's first line
(its stop handler, :mod:`monopod_msgs_py.stop_signals`) before mcap and numpy are loaded.
"""
from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {"BagError": "writer", "BagWriteError": "writer", "BagWriter": "writer",
            "TopicInfo": "writer", "BagMessage": "reader", "BagReader": "reader",
            "RecoverResult": "reader", "recover": "reader"}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'monopod_bag' has no attribute {name!r}")
    return getattr(importlib.import_module(f"monopod_bag.{_EXPORTS[name]}"), name)


def __dir__() -> list[str]:
    return __all__
