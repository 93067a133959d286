"""rosbag2-compatible MCAP bags without rosbag2: write, read, inspect, salvage.

Bags written here open with ``ros2 bag`` (Jazzy), ``rosbags`` and ``mcap``/``mcap_ros2``.
"""
import sys

# `python -m monopod_bag.record_node` imports this package (mcap, numpy: a second or more on a
# loaded machine) before the node module's own first line: note stop signals from here, so a
# SIGINT / SIGTERM during that import also ends the node cleanly (monopod_msgs_py.stop_signals).
if sys.orig_argv[1:3] in (["-m", "monopod_bag.record_node"], ["-m", "monopod_bag.play_node"]):
    from monopod_msgs_py import stop_signals
    stop_signals.install()

from monopod_bag.reader import BagError, BagMessage, BagReader, RecoverResult, recover  # noqa: E402
from monopod_bag.writer import BagWriteError, BagWriter, TopicInfo  # noqa: E402

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriteError", "BagWriter", "RecoverResult",
           "TopicInfo", "recover"]
