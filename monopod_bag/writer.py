"""Write rosbag2 bags (MCAP storage) without rosbag2.

A bag is a directory ``<bag>/`` holding ``<bag>_0.mcap`` and, once closed, ``metadata.yaml``
(``rosbag2_bagfile_information``, version 9), the layout ``ros2 bag record -s mcap`` produces:

* MCAP header profile ``ros2``; one schema per type (encoding ``ros2msg``, data = the full
  concatenated ``.msg`` text, :func:`monopod_msgs_py.msgdef.full_text`); one channel per topic
  (message encoding ``cdr``, metadata ``offered_qos_profiles`` as a YAML string and
  ``topic_type_hash``); message ``log_time`` = receive time, ``publish_time`` = send time.
* Before the footer, a metadata record ``rosbag2`` whose ``serialized_metadata`` is the same
  BagMetadata YAML as ``metadata.yaml``; Statistics, chunk and message indexes in the summary.

Crash safety: messages are grouped in zstd-compressed chunks, closed when they outgrow
``chunk_size`` bytes (uncompressed, default 32 KiB) or span ``chunk_duration_s`` of log time
(default 80 ms); the recorder also writes a chunk whose first message is 80 ms old
(:meth:`BagWriter.flush_stale`, every 20 ms). Each closed chunk goes to the kernel in one
``pwrite`` followed by a provisional DataEnd + Footer (no summary), overwritten by the next
chunk, so after a SIGKILL the file is a valid MCAP file holding every closed chunk: the
``mcap`` and ``mcap_ros2`` readers and ``rosbags`` (given the ``.mcap`` file) read it as is.
The open chunk is lost: at most 32 KiB and about 100 ms of receive time. The killed bag has
no summary and no ``metadata.yaml``; :func:`monopod_bag.reader.recover` rewrites its
chunks into a new closed bag.

A full disk: the writer keeps a reserve file in the bag directory (:class:`_Reserve`, twice
what the summary and ``metadata.yaml`` would need, grown as chunks accumulate). When a chunk
does not fit, the writer forgets it (chunk index, statistics, data CRC and counts back to the
last chunk on disk), deletes the reserve and closes the bag in the room it made: a closed bag
of every chunk written before, ``metadata.yaml`` included.
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.data_stream import RecordBuilder
from mcap.records import DataEnd, Footer
from mcap.writer import CompressionType, Writer

from monopod_msgs_py import files, msgdef
from monopod_msgs_py.topics import QosSpec

DEFAULT_CHUNK_SIZE = 32 * 1024
DEFAULT_CHUNK_DURATION_S = 0.08
"""Log-time span after which the open chunk is written out, whatever its size [s]."""
MCAP_MAGIC = b"\x89MCAP0\r\n"
ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
_ZERO_DURATION = {"sec": 0, "nsec": 0}  # rmw "unspecified" = the middleware default


class BagError(Exception):
    """A bag cannot be read or written; ``str()`` is a one-line explanation for the user."""


class BagDiskFull(BagError):
    """The disk filled while writing: the bag holds the chunks written before, as a valid
    (unclosed) MCAP file; :meth:`BagWriter.close` still tries to finish it."""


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


def _provisional_tail() -> bytes:
    """DataEnd (no CRC) + Footer (no summary) + magic: what makes a partial file valid MCAP."""
    builder = RecordBuilder()
    DataEnd(data_section_crc=0).write(builder)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(builder)
    return bytes(builder.end()) + MCAP_MAGIC


class _KernelSink:
    """Write-through file that is a readable MCAP file after every completed chunk.

    ``mcap.writer.Writer`` wraps raw files in a BufferedWriter, which would keep completed
    chunks in process memory where a SIGKILL loses them; this object is not a RawIOBase, so
    the writer uses it as is. What the writer writes (whole records, once per chunk) is held
    until :meth:`commit`, which hands it to the kernel in one ``pwrite`` together with a
    provisional end (:func:`_provisional_tail`) over the previous one. A killed recording
    therefore ends in a valid footer: third-party readers (``mcap``, ``mcap_ros2``,
    ``rosbags``) read every chunk it wrote, by a linear scan since it has no summary yet.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._end = 0          # bytes of real records on disk (the tail follows them)
        self._pending: list[bytes] = []
        self._pending_len = 0
        self._tail = _provisional_tail()
        self.closed = False

    def write(self, data: bytes) -> int:
        self._pending.append(bytes(data))
        self._pending_len += len(data)
        return len(data)

    def tell(self) -> int:
        return self._end + self._pending_len

    @property
    def pending(self) -> list[bytes]:
        """Written records waiting for :meth:`commit` (truthy when there are any)."""
        return self._pending

    def commit(self, final: bool = False) -> None:
        """Put the pending records (and, unless ``final``, the provisional tail) on disk."""
        if not self._pending and not final:
            return
        data = memoryview(b"".join(self._pending) + (b"" if final else self._tail))
        offset = self._end
        try:
            while data:
                n = os.pwrite(self._fd, data, offset)
                data, offset = data[n:], offset + n
        except OSError:
            # A full disk mid-chunk: drop what did not fit and put the provisional end back
            # after the last whole record, so the file stays a valid MCAP file of every
            # chunk written before (freeing the space the partial write took).
            self._pending.clear()
            self._pending_len = 0
            self.restore_tail()
            raise
        self._end += self._pending_len
        self._pending.clear()
        self._pending_len = 0
        if final:
            os.ftruncate(self._fd, self._end)  # drop the last provisional tail

    def restore_tail(self) -> None:
        """Cut the file back to the last whole record plus the provisional end (best
        effort: the tail overwrites bytes already allocated)."""
        try:
            os.pwrite(self._fd, self._tail, self._end)
            os.ftruncate(self._fd, self._end + len(self._tail))
        except OSError:
            pass

    def close(self) -> None:
        try:
            self.commit(final=True)
        finally:
            self.closed = True
            os.close(self._fd)

    def abandon(self) -> None:
        """Close, leaving the records on disk and the provisional end after them."""
        if self.closed:
            return
        self.closed = True
        self.restore_tail()
        os.close(self._fd)


_RESERVE_BASE = 256 * 1024
"""Reserve for the summary's fixed part (schemas, channels, statistics, the metadata record)
and ``metadata.yaml`` [bytes], before it scales with the chunks."""
_RESERVE_PER_CHUNK = 64
_RESERVE_PER_CHUNK_CHANNEL = 16
"""Summary bytes per chunk index: fixed fields, plus a message-index offset per channel."""


class _Reserve:
    """A preallocated file whose deletion gives a full disk back the room to close a bag."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.size = 0

    def ensure(self, size: int) -> None:
        """Grow the reserve to at least ``size`` bytes (to twice that, so that it grows
        rarely); OSError when the disk has no room."""
        if size <= self.size:
            return
        target = 2 * size
        fd = os.open(self.path, os.O_WRONLY | os.O_CREAT, 0o644)
        try:
            os.posix_fallocate(fd, 0, target)
        finally:
            os.close(fd)
        self.size = target

    def release(self) -> None:
        """Delete the reserve (idempotent)."""
        self.path.unlink(missing_ok=True)
        self.size = 0


@dataclass(frozen=True)
class _Committed:
    """What the writer knew when its last chunk reached the disk (see :meth:`_ChunkWriter.
    snapshot`): a full disk rolls back to it."""

    chunk_count: int
    statistics: dict[str, Any]
    data_crc: int
    topic_counts: dict[str, int]
    span: tuple[int | None, int, int]


class _ChunkWriter(Writer):
    """``mcap.writer.Writer`` whose open chunk can be closed on demand.

    The MCAP library closes a chunk only when it outgrows ``chunk_size``; bounding what a
    SIGKILL loses in *time* (a slow topic fills 32 KiB in minutes) needs the chunk closed
    after a log-time span or wall-clock age too. The library keeps the builder and the
    finaliser private (name-mangled); ``requirements.txt`` pins the version and
    ``test_bag.py`` checks the chunk bounds, so a change shows up as a test failure.
    """

    @property
    def chunk_builder(self) -> Any:
        """The library's builder of the open chunk (``num_messages``, ``message_start_time``,
        ``message_end_time``); one object for the writer's life (``reset`` between chunks)."""
        return self._Writer__chunk_builder

    @property
    def open_chunk_span(self) -> tuple[int, int, int]:
        """(messages, first log time, last log time) of the chunk being built."""
        builder = self.chunk_builder
        return builder.num_messages, builder.message_start_time, builder.message_end_time

    def close_chunk(self) -> None:
        """Write the open chunk now (no-op when it holds no message)."""
        self._Writer__finalize_chunk()

    @property
    def chunk_count(self) -> int:
        """Chunks indexed so far (in the summary to be)."""
        return len(self._Writer__chunk_indices)

    def snapshot(self) -> tuple[int, dict[str, Any], int]:
        """(chunks indexed, statistics fields, data-section CRC) as of now."""
        stats = self._Writer__statistics
        fields = dict(vars(stats))
        fields["channel_message_counts"] = dict(stats.channel_message_counts)
        return self.chunk_count, fields, self._Writer__data_section_crc

    def roll_back(self, chunk_count: int, statistics: dict[str, Any], data_crc: int) -> None:
        """Forget the chunks after the first ``chunk_count`` and the open chunk: the summary
        then indexes only what reached the disk."""
        del self._Writer__chunk_indices[chunk_count:]
        stats = self._Writer__statistics
        for name, value in statistics.items():
            setattr(stats, name, dict(value) if isinstance(value, dict) else value)
        self._Writer__data_section_crc = data_crc
        self.chunk_builder.reset()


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
    chunk_duration_s : float
        The open chunk is written once its messages span this much log time [s], whatever
        its size; with :meth:`flush_stale` called periodically this bounds a SIGKILL's loss
        in time (module docstring).
    overwrite : bool
        Replace an existing directory instead of refusing.

    Examples
    --------
    >>> with BagWriter("run1") as bag:                                      # doctest: +SKIP
    ...     bag.add_topic("/monopod/imu", "sensor_msgs/msg/Imu", SENSOR_QOS)
    ...     bag.write_message("/monopod/imu", msg, log_time_ns=t_ns)
    """

    def __init__(self, bag_dir: str | Path, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 compression: str = "zstd", overwrite: bool = False,
                 chunk_duration_s: float = DEFAULT_CHUNK_DURATION_S) -> None:
        compressions = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                        "none": CompressionType.NONE}
        if compression not in compressions:
            raise BagWriteError(f"compression must be one of {sorted(compressions)}, "
                                f"got {compression!r}")
        if chunk_size < 1:
            raise BagWriteError(f"chunk_size must be >= 1 byte, got {chunk_size}")
        if not 0 < chunk_duration_s <= 3600:
            raise BagWriteError(f"chunk_duration_s must be in (0, 3600] s, got "
                                f"{chunk_duration_s}")
        self.chunk_duration_ns = int(chunk_duration_s * 1e9)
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
        try:
            self._sink = _KernelSink(self.path / self.relative_path)
        except OSError as exc:
            raise BagWriteError(f"cannot create {self.path / self.relative_path}: "
                                f"{exc.strerror}") from None
        # Data CRCs on: `bag info` verifies the data section as well as each chunk.
        self._mcap = _ChunkWriter(self._sink, chunk_size=chunk_size,
                                  compression=compressions[compression], enable_data_crcs=True)
        self._mcap.start(profile="ros2", library="monopod_bag")
        self._sink.commit()
        self._builder = self._mcap.chunk_builder
        self._state = _State()
        self._serialize = None
        self.closed = False
        self._file_path = self.path / self.relative_path
        self.disk_full: str | None = None
        """One line (path, free space) once the disk filled; the bag then keeps every chunk
        written before, and :meth:`close` closes it in the room of the reserve."""
        self.summary_written = False
        """Whether :meth:`close` wrote the summary (also after a full disk, in the reserve's
        room); False: a valid MCAP file without summary (``monopod bag recover``)."""
        self._reserve = _Reserve(self.path / f".{self.path.name}.reserve")
        self._schema_bytes = 0
        self._committed = self._snapshot()
        try:
            self._reserve.ensure(_RESERVE_BASE)
        except OSError as exc:
            self._reserve.release()
            shutil.rmtree(self.path, ignore_errors=True)
            raise BagWriteError(f"{files.disk_full_message(self.path)}: no room to start a "
                                f"bag" if files.is_disk_full(exc) else
                                f"cannot create {self._reserve.path}: {exc.strerror}") from None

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
            self._schema_bytes += len(definition)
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
        if self.disk_full is not None:
            raise BagDiskFull(self.disk_full)
        mcap = self._mcap
        mcap.add_message(channel, log_time_ns, data,
                         log_time_ns if publish_time_ns is None else publish_time_ns)
        self._state.topics[topic].message_count += 1
        self._state.span.add(log_time_ns)
        builder = self._builder  # per-message path: attribute reads only
        if builder.message_end_time - builder.message_start_time >= self.chunk_duration_ns \
                and builder.num_messages:
            mcap.close_chunk()
        if self._sink.pending:  # a chunk was closed (by size or span): on disk now
            self._commit()

    def _commit(self) -> None:
        if self.disk_full is not None:
            self._sink.pending.clear()
            raise BagDiskFull(self.disk_full)
        try:
            self._sink.commit()
            self._committed = self._snapshot()
            self._reserve.ensure(self._summary_bound())
        except OSError as exc:
            if not files.is_disk_full(exc):
                raise
            self._on_disk_full()
            raise BagDiskFull(self.disk_full) from None

    def _snapshot(self) -> _Committed:
        chunks, statistics, crc = self._mcap.snapshot()
        span = self._state.span
        return _Committed(chunks, statistics, crc,
                          {name: t.message_count for name, t in self._state.topics.items()},
                          (span.start_ns, span.end_ns, span.count))

    def _summary_bound(self) -> int:
        """Bytes the summary and ``metadata.yaml`` need at most with the chunks so far."""
        channels = len(self._state.channels)
        return (_RESERVE_BASE + 2 * self._schema_bytes + self._mcap.chunk_count
                * (_RESERVE_PER_CHUNK + _RESERVE_PER_CHUNK_CHANNEL * channels))

    def _on_disk_full(self) -> None:
        """Roll back to the last chunk on disk and free the reserve for closing."""
        self.disk_full = (f"{files.disk_full_message(self._file_path)}: the bag keeps what "
                          f"was written before")
        done = self._committed
        self._mcap.roll_back(done.chunk_count, done.statistics, done.data_crc)
        for name, topic in self._state.topics.items():
            topic.message_count = done.topic_counts.get(name, 0)
        span = self._state.span
        span.start_ns, span.end_ns, span.count = done.span
        self._reserve.release()

    def flush_stale(self, now_ns: int) -> bool:
        """Write the open chunk if its first message is ``chunk_duration_s`` older than now.

        Call it periodically with the clock the log times come from (the recorder: every
        20 ms with the system clock), so a message reaches the disk within about
        ``chunk_duration_s`` even when no further message arrives. Returns whether a chunk
        was written.
        """
        count, first, _ = self._mcap.open_chunk_span
        if self.closed or not count or now_ns - first < self.chunk_duration_ns:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Write the open chunk now (a readable MCAP file on disk afterwards)."""
        if self.closed:
            return
        self._mcap.close_chunk()
        self._commit()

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
        try:
            self._finish()
        except OSError as exc:
            if not files.is_disk_full(exc):
                raise
            # No room even so: the file keeps its provisional end (a valid MCAP file of every
            # whole chunk; `monopod bag recover` adds the summary elsewhere).
            if self.disk_full is None:
                self.disk_full = files.disk_full_message(self._file_path)
            self._sink.abandon()            # a no-op if the failure closed it already
        finally:
            self._reserve.release()

    def _finish(self) -> None:
        """Close the open chunk (it fits in the reserve's room or is rolled back), write
        the summary and ``metadata.yaml``."""
        try:
            self._mcap.close_chunk()
            self._commit()
        except BagDiskFull:
            pass                        # rolled back to the last chunk on disk
        self._reserve.release()         # its room is the summary's
        info = self.metadata()
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(info)})
        self._mcap.finish()
        self._sink.close()
        self.summary_written = True
        with files.atomic_write(self.path / "metadata.yaml") as f:  # never half-written
            f.write(_dump({"rosbag2_bagfile_information": info}))

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
