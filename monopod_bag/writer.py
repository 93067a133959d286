"""Write rosbag2 bags (MCAP storage) without rosbag2.

A bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and, once closed, ``metadata.yaml``
(``rosbag2_bagfile_information``, version 9), the layout ``ros2 bag record -s mcap`` produces:

* MCAP header profile ``ros2``; one schema per type (encoding ``ros2msg``, data = the full
  concatenated ``.msg`` text, :func:`monopod_bag.msgdef.full_text`); one channel per topic
  (message encoding ``cdr``, metadata ``offered_qos_profiles`` as a YAML string and
  ``topic_type_hash``); message ``log_time`` = receive time, ``publish_time`` = send time.
* Before the footer, a metadata record ``rosbag2`` whose ``serialized_metadata`` is the same
  BagMetadata YAML as ``metadata.yaml``; Statistics, chunk and message indexes in the summary.

Crash safety: messages are grouped in zstd-compressed chunks of ``chunk_size`` bytes
(uncompressed). Each completed chunk goes to the kernel in a single unbuffered write, so a
SIGKILL loses at most the open chunk: with the default 32 KiB about 200 sensor messages, i.e.
about 70 ms of a 1 kHz, three-topic recording. The killed bag has no summary and no
``metadata.yaml``; :func:`monopod_bag.reader.recover` rewrites its intact chunks into a
new complete bag.
"""
from __future__ import annotations

import io
import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType, Writer

from monopod_msgs_py.topics import QosSpec
from monopod_bag import msgdef

DEFAULT_CHUNK_SIZE = 32 * 1024
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
_ZERO_DURATION = {"sec": 0, "nsec": 0}  # rmw "unspecified" = the middleware default


class BagError(Exception):
    """A bag cannot be read or written; ``str()`` is a one-line explanation for the user."""


class BagWriteError(BagError):
    """The bag cannot be created or written."""


def qos_dict(qos: QosSpec) -> dict[str, Any]:
    """rosbag2 (metadata version 9) dictionary of a QoS profile."""
    return {
        "history": qos.history,
        "depth": qos.depth,
        "reliability": qos.reliability,
        "durability": qos.durability,
        "deadline": dict(_ZERO_DURATION),
        "lifespan": dict(_ZERO_DURATION),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_ZERO_DURATION),
        "avoid_ros_namespace_conventions": False,
    }


@dataclass
class TopicInfo:
    """What the writer tracks per topic (also the reader's view of a topic)."""

    name: str
    ros_type: str
    qos: list[dict[str, Any]]
    type_hash: str = ""
    message_count: int = 0

    def metadata(self) -> dict[str, Any]:
        """``topics_with_message_count`` entry of the bag metadata."""
        return {"topic_metadata": {"name": self.name, "type": self.ros_type,
                                   "serialization_format": "cdr",
                                   "offered_qos_profiles": self.qos,
                                   "type_description_hash": self.type_hash},
                "message_count": self.message_count}


@dataclass
class _Span:
    start_ns: int | None = None
    end_ns: int = 0
    count: int = 0

    def add(self, t_ns: int) -> None:
        self.start_ns = t_ns if self.start_ns is None else min(self.start_ns, t_ns)
        self.end_ns = max(self.end_ns, t_ns)
        self.count += 1


class _KernelSink:
    """Write-through file: every write the MCAP writer makes reaches the kernel at once.

    ``mcap.writer.Writer`` wraps raw files in a BufferedWriter, which would keep completed
    chunks in process memory where a SIGKILL loses them; this object is not a RawIOBase, so
    the writer uses it as is. The writer only writes whole records, once per chunk.
    """

    def __init__(self, path: Path) -> None:
        self._file = io.FileIO(path, "wb")

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        while view:
            view = view[self._file.write(view):]
        return len(data)

    def tell(self) -> int:
        return self._file.tell()

    def close(self) -> None:
        self._file.close()


def bag_metadata(relative_path: str, topics: list[TopicInfo], span_start_ns: int | None,
                 span_end_ns: int, count: int, compression: str) -> dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a single-file bag."""
    start = span_start_ns or 0
    duration = span_end_ns - start if span_start_ns is not None else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [t.metadata() for t in topics],
        # Chunk compression lives inside MCAP; rosbag2's own (file/message) compression is off.
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [relative_path],
        "files": [{"path": relative_path,
                   "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration},
                   "message_count": count}],
        "custom_data": {"compression": compression},
        "ros_distro": ROS_DISTRO,
    }


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


@dataclass
class _State:
    topics: dict[str, TopicInfo] = field(default_factory=dict)
    channels: dict[str, int] = field(default_factory=dict)
    schemas: dict[str, int] = field(default_factory=dict)
    span: _Span = field(default_factory=_Span)


class BagWriter:
    """Writes one rosbag2 MCAP bag directory.

    Parameters
    ----------
    bag_dir : str or Path
        Bag directory to create; its last component also names the MCAP file.
    chunk_size : int
        Uncompressed chunk size [bytes]; bounds what a SIGKILL can lose (module docstring).
    compression : str
        ``"zstd"`` (default), ``"lz4"`` or ``"none"`` chunk compression.
    overwrite : bool
        Replace an existing directory instead of refusing.

    Examples
    --------
    >>> with BagWriter("run1") as bag:                                      # doctest: +SKIP
    ...     bag.add_topic("/monopod/imu", "sensor_msgs/msg/Imu", SENSOR_QOS)
    ...     bag.write_message("/monopod/imu", msg, log_time_ns=t_ns)
    """

    def __init__(self, bag_dir: str | Path, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", overwrite: bool = False) -> None:
        compressions = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                        "none": CompressionType.NONE}
        if compression not in compressions:
            raise BagWriteError(f"compression must be one of {sorted(compressions)}, "
                                f"got {compression!r}")
        if chunk_size < 1:
            raise BagWriteError(f"chunk_size must be >= 1 byte, got {chunk_size}")
        self.path = Path(bag_dir)
        if self.path.exists():
            if not overwrite:
                raise BagWriteError(f"bag {self.path} already exists (choose a new name or "
                                    "overwrite)")
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        try:
            self.path.mkdir(parents=True)
        except OSError as exc:
            raise BagWriteError(f"cannot create bag directory {self.path}: {exc.strerror}") \
                from None
        self.relative_path = f"{self.path.name}_0.mcap"
        self.compression = compression
        self._sink = _KernelSink(self.path / self.relative_path)
        self._mcap = Writer(self._sink, chunk_size=chunk_size,
                            compression=compressions[compression])
        self._mcap.start(profile="ros2", library="monopod_bag")
        self._state = _State()
        self._serialize = None
        self.closed = False

    # -- topics --------------------------------------------------------------------------------

    def add_topic(self, name: str, ros_type: str, qos: QosSpec | None = None, *,
                  definition: str | None = None, offered_qos: list[dict[str, Any]] | None = None,
                  type_hash: str | None = None) -> None:
        """Declare a topic before writing to it (re-declaring the same type is a no-op).

        Parameters
        ----------
        name, ros_type : str
            Topic name and interface name (``pkg/msg/Type``).
        qos : QosSpec, optional
            QoS the topic was offered with (stored for playback).
        definition, offered_qos, type_hash : optional
            Schema text, rosbag2 QoS dicts and type hash to store verbatim (when copying a bag)
            instead of looking them up / deriving them from ``qos``.
        """
        state = self._state
        if name in state.topics:
            if state.topics[name].ros_type != ros_type:
                raise BagWriteError(f"topic {name} already has type "
                                    f"{state.topics[name].ros_type}, not {ros_type}")
            return
        if definition is None:
            try:
                definition = msgdef.full_text(ros_type)
            except msgdef.DefinitionNotFound as exc:
                raise BagWriteError(f"topic {name}: {exc}") from None
        if ros_type not in state.schemas:
            state.schemas[ros_type] = self._mcap.register_schema(
                name=ros_type, encoding="ros2msg", data=definition.encode())
        if offered_qos is None:
            offered_qos = [qos_dict(qos)] if qos is not None else []
        info = TopicInfo(name, ros_type, offered_qos,
                         msgdef.type_hash(ros_type) if type_hash is None else type_hash)
        state.channels[name] = self._mcap.register_channel(
            topic=name, message_encoding="cdr", schema_id=state.schemas[ros_type],
            metadata={"offered_qos_profiles": _dump(info.qos) if info.qos else "",
                      "topic_type_hash": info.type_hash})
        state.topics[name] = info

    # -- messages ------------------------------------------------------------------------------

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        """Append one CDR-serialized message.

        Parameters
        ----------
        topic : str
            A topic declared with :meth:`add_topic`.
        data : bytes
            CDR bytes, as from ``rclpy.serialization.serialize_message``.
        log_time_ns : int
            Receive time [ns]; drives playback timing.
        publish_time_ns : int, optional
            Send time [ns] (e.g. the header stamp); defaults to ``log_time_ns``.
        """
        try:
            channel = self._state.channels[topic]
        except KeyError:
            raise BagWriteError(f"topic {topic} was not added to the bag") from None
        if self.closed:
            raise BagWriteError(f"bag {self.path} is closed")
        self._mcap.add_message(channel, log_time_ns, data,
                               log_time_ns if publish_time_ns is None else publish_time_ns)
        self._state.topics[topic].message_count += 1
        self._state.span.add(log_time_ns)

    def write_message(self, topic: str, msg: Any, log_time_ns: int,
                      publish_time_ns: int | None = None) -> None:
        """Serialize an rclpy message and append it (see :meth:`write`)."""
        if self._serialize is None:
            from rclpy.serialization import serialize_message
            self._serialize = serialize_message
        self.write(topic, self._serialize(msg), log_time_ns, publish_time_ns)

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self._state.span.count

    # -- closing -------------------------------------------------------------------------------

    def metadata(self) -> dict[str, Any]:
        """The bag's ``rosbag2_bagfile_information`` as of now."""
        span = self._state.span
        return bag_metadata(self.relative_path, list(self._state.topics.values()),
                            span.start_ns, span.end_ns, span.count, self.compression)

    def close(self) -> None:
        """Write the summary, the ``rosbag2`` metadata record and ``metadata.yaml``. Idempotent."""
        if self.closed:
            return
        self.closed = True
        info = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
        self._mcap.finish()
        self._sink.close()
        tmp = self.path / "metadata.yaml.tmp"
        tmp.write_text(_dump({"rosbag2_bagfile_information": info}))
        os.replace(tmp, self.path / "metadata.yaml")  # never a half-written metadata.yaml

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
