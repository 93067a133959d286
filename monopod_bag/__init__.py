"""rosbag2-compatible MCAP bags without rosbag2: write, read, inspect, salvage.

Bags written here open with ``ros2 bag`` (Jazzy), ``rosbags`` and ``mcap``/``mcap_ros2``.
"""
from monopod_bag.reader import BagError, BagMessage, BagReader, RecoverResult, recover
from monopod_bag.writer import BagWriteError, BagWriter, TopicInfo

__all__ = ["BagError", "BagMessage", "BagReader", "BagWriteError", "BagWriter", "RecoverResult",
           "TopicInfo", "recover"]
