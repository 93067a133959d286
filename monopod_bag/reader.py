"""Read rosbag2 MCAP bags (ours or ``ros2 bag record``'s) and salvage killed recordings.

Every failure surfaces as :class:`BagError` with a one-line message naming the bag and the
problem (missing, not MCAP, truncated, corrupted chunk, unknown message type), never as a
traceback from deep inside the MCAP library.
"""
from __future__ import annotations

import importlib
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
import zstandard
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from monopod_bag.writer import BagError, BagWriter, TopicInfo

MCAP_MAGIC = b"\x89MCAP0\r\n"
# Every way the MCAP library and its decompressors report a damaged file.
_DAMAGE = (McapError, ValueError, struct.error, zlib.error, zstandard.ZstdError, EOFError,
           KeyError, IndexError, MemoryError)


@dataclass(frozen=True)
class BagMessage:
    """One stored message (CDR bytes; decode with :meth:`BagReader.decode`)."""

    topic: str
    ros_type: str
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def _damage(path: Path, exc: BaseException) -> BagError:
    detail = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    return BagError(f"{path}: corrupted bag ({detail}); `monopod bag recover` salvages the "
                    "readable part")


def mcap_path(bag: str | Path) -> Path:
    """The MCAP file of a bag directory (via ``metadata.yaml`` if present) or of a file path."""
    path = Path(bag)
    if path.is_file():
        return path
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
            files = info["relative_file_paths"]
        except (yaml.YAMLError, KeyError, TypeError) as exc:
            raise BagError(f"{meta}: not a rosbag2 metadata file ({type(exc).__name__})") \
                from None
        if info.get("storage_identifier") != "mcap":
            raise BagError(f"{path}: storage {info.get('storage_identifier')!r} is not "
                           "supported (only mcap)")
        if len(files) != 1:
            raise BagError(f"{path}: split bags ({len(files)} files) are not supported")
        file = path / Path(files[0]).name
        if not file.is_file():
            raise BagError(f"{path}: metadata.yaml names {file.name}, which is missing")
        return file
    candidates = sorted(path.glob("*.mcap"))
    if len(candidates) != 1:
        raise BagError(f"{path}: not a bag (no metadata.yaml and {len(candidates)} .mcap files)")
    return candidates[0]


def _check_complete(path: Path) -> None:
    size = path.stat().st_size
    with path.open("rb") as f:
        head = f.read(len(MCAP_MAGIC))
        f.seek(max(0, size - len(MCAP_MAGIC)))
        tail = f.read(len(MCAP_MAGIC))
    if head != MCAP_MAGIC:
        raise BagError(f"{path}: not an MCAP file")
    if size < 2 * len(MCAP_MAGIC) or tail != MCAP_MAGIC:
        raise BagError(f"{path}: truncated bag (no MCAP footer: the recorder was killed or the "
                       "disk filled); `monopod bag recover` salvages the complete chunks")


def message_class(ros_type: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (BagError if not installed)."""
    try:
        package, _, name = ros_type.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"message type {ros_type} is not installed, cannot decode it") from None


class BagReader:
    """Random-access reader of one complete bag.

    Parameters
    ----------
    bag : str or Path
        Bag directory or ``.mcap`` file.
    """

    def __init__(self, bag: str | Path) -> None:
        self.path = mcap_path(bag)
        _check_complete(self.path)
        self._file = self.path.open("rb")
        try:
            self._reader = SeekingReader(self._file, validate_crcs=True)
            summary = self._reader.get_summary()
        except _DAMAGE as exc:
            self._file.close()
            raise _damage(self.path, exc) from None
        if summary is None or summary.statistics is None:
            self._file.close()
            raise BagError(f"{self.path}: MCAP file has no summary/statistics section")
        self._summary = summary
        self._types = {cid: summary.schemas[ch.schema_id].name if ch.schema_id else ""
                       for cid, ch in summary.channels.items()}
        self._classes: dict[str, type] = {}

    # -- summary -------------------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics by name with type, offered QoS, type hash and message count."""
        counts = self._summary.statistics.channel_message_counts
        out = {}
        for cid, ch in self._summary.channels.items():
            qos = yaml.safe_load(ch.metadata.get("offered_qos_profiles") or "[]") or []
            out[ch.topic] = TopicInfo(ch.topic, self._types[cid], qos,
                                      ch.metadata.get("topic_type_hash", ""),
                                      counts.get(cid, 0))
        return out

    @property
    def message_count(self) -> int:
        """Total number of messages."""
        return self._summary.statistics.message_count

    @property
    def start_ns(self) -> int:
        """Earliest log time [ns]."""
        return self._summary.statistics.message_start_time

    @property
    def end_ns(self) -> int:
        """Latest log time [ns]."""
        return self._summary.statistics.message_end_time

    @property
    def size_bytes(self) -> int:
        """Size of the MCAP file [bytes]."""
        return self.path.stat().st_size

    def schema_text(self, ros_type: str) -> str:
        """Stored message definition of a type."""
        for schema in self._summary.schemas.values():
            if schema.name == ros_type:
                return schema.data.decode()
        raise BagError(f"{self.path}: no schema for {ros_type}")

    def bag_metadata(self) -> dict[str, Any] | None:
        """The ``serialized_metadata`` of the ``rosbag2`` metadata record, if any."""
        try:
            for record in self._reader.iter_metadata():
                if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                    return yaml.safe_load(record.metadata["serialized_metadata"])
        except _DAMAGE as exc:
            raise _damage(self.path, exc) from None
        return None

    # -- messages ------------------------------------------------------------------------------

    def raw_messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                     end_ns: int | None = None, log_time_order: bool = True,
                     ) -> Iterator[BagMessage]:
        """Messages in log-time order, optionally filtered.

        Parameters
        ----------
        topics : iterable of str, optional
            Only these topics (unknown names raise BagError).
        start_ns, end_ns : int, optional
            Half-open log-time window ``[start_ns, end_ns)``.
        log_time_order : bool
            False yields them in file order instead, about three times faster (the MCAP
            library merges chunks through a heap otherwise); each topic is still in order
            when the recorder wrote it in order.
        """
        wanted = None if topics is None else list(topics)
        if wanted is not None:
            missing = sorted(set(wanted) - {ch.topic for ch in self._summary.channels.values()})
            if missing:
                raise BagError(f"{self.path}: no topic {', '.join(missing)} in the bag")
        try:
            for _, channel, message in self._reader.iter_messages(
                    topics=wanted, start_time=start_ns, end_time=end_ns,
                    log_time_order=log_time_order):
                yield BagMessage(channel.topic, self._types[channel.id], message.log_time,
                                 message.publish_time, message.data)
        except _DAMAGE as exc:
            raise _damage(self.path, exc) from None

    def decode(self, message: BagMessage) -> Any:
        """The rclpy message object of a stored message."""
        from rclpy.serialization import deserialize_message
        cls = self._classes.get(message.ros_type)
        if cls is None:
            cls = self._classes[message.ros_type] = message_class(message.ros_type)
        try:
            return deserialize_message(message.data, cls)
        except Exception as exc:  # rclpy raises bare Exceptions for malformed CDR
            raise BagError(f"{self.path}: cannot decode a {message.ros_type} message on "
                           f"{message.topic} ({exc})") from None

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None) -> Iterator[tuple[BagMessage, Any]]:
        """Like :meth:`raw_messages`, with each message also decoded to an rclpy object."""
        for m in self.raw_messages(topics, start_ns, end_ns):
            yield m, self.decode(m)

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- salvage -------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecoverResult:
    """Outcome of :func:`recover`."""

    path: Path
    message_count: int
    complete_source: bool


def _readable_records(path: Path) -> Iterator[Schema | Channel | Message]:
    """Schemas, channels and messages of every intact chunk, in file order, up to the damage."""
    with path.open("rb") as f:
        stream = StreamReader(f, emit_chunks=True, validate_crcs=False)
        try:
            for record in stream.records:
                if isinstance(record, Chunk):
                    # A chunk is all or nothing: its CRC covers the whole uncompressed data.
                    yield from (r for r in breakup_chunk(record, validate_crc=True)
                                if isinstance(r, (Schema, Channel, Message)))
                elif isinstance(record, (Schema, Channel, Message)):
                    yield record
        except _DAMAGE:
            return  # the readable prefix ends here


def recover(bag: str | Path, out: str | Path | None = None) -> RecoverResult:
    """Copy the readable prefix of a (possibly truncated) bag into a new, complete bag.

    Parameters
    ----------
    bag : str or Path
        Damaged bag directory or ``.mcap`` file.
    out : str or Path, optional
        New bag directory; default ``<bag>_recovered`` next to the source.

    Returns
    -------
    RecoverResult
        Where the new bag is and how many messages it holds.
    """
    src = mcap_path(bag)
    try:
        _check_complete(src)
        complete = True
    except BagError:
        complete = False
    bag_dir = Path(bag) if Path(bag).is_dir() else src.with_suffix("")
    dest = Path(out) if out is not None else bag_dir.with_name(bag_dir.name + "_recovered")
    with src.open("rb") as f:
        if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagError(f"{src}: not an MCAP file, nothing to recover")
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    with BagWriter(dest) as writer:
        for record in _readable_records(src):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
                schema = schemas.get(record.schema_id)
                if schema is None:
                    continue  # schemaless channels cannot be decoded by ROS tools
                qos = yaml.safe_load(record.metadata.get("offered_qos_profiles") or "[]") or []
                writer.add_topic(record.topic, schema.name, definition=schema.data.decode(),
                                 offered_qos=qos,
                                 type_hash=record.metadata.get("topic_type_hash", ""))
            elif record.channel_id in channels and channels[record.channel_id].schema_id in schemas:
                writer.write(channels[record.channel_id].topic, record.data, record.log_time,
                             record.publish_time)
        count = writer.message_count
    return RecoverResult(dest, count, complete)
