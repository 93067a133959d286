"""Read rosbag2 MCAP bags (ours or ``ros2 bag record``'s) and salvage killed recordings.

Every failure surfaces as :class:`BagError` with a one-line message naming the bag and the
problem (missing, not MCAP, truncated, corrupted chunk, unknown message type), never as a
traceback from deep inside the MCAP library.
"""
from __future__ import annotations

import heapq
import importlib
import itertools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import yaml
from mcap.reader import SeekingReader
from mcap.records import Channel, Schema

from monopod_msgs_py import yaml12
from monopod_bag.rosbag2_meta import (bag_files, parse_profiles, read_metadata,
                                            topic_qos_from_metadata)
from monopod_bag.scan import DAMAGE as _DAMAGE
from monopod_bag.scan import MCAP_MAGIC, ChunkReport, describe, intact_records, scan
from monopod_bag.writer import BagError, BagWriter, TopicInfo

_TYPE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*/(msg/)?[A-Za-z][A-Za-z0-9_]*$")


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
    """The MCAP file of a single-file bag (BagError for split bags: use :func:`bag_files`)."""
    files = bag_files(bag)
    if len(files) != 1:
        raise BagError(f"{bag}: split bag of {len(files)} files; open it with BagReader")
    return files[0]


def _check_complete(path: Path) -> None:
    if not path.is_file():
        raise BagError(f"{path}: no such file")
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


class _McapFile:
    """One MCAP file of a bag, opened through its (CRC-checked) summary."""

    def __init__(self, path: Path) -> None:
        self.path = path
        _check_complete(path)
        self.file = path.open("rb")
        try:
            self.reader = SeekingReader(self.file, validate_crcs=True)
            summary = self.reader.get_summary()
        except _DAMAGE as exc:
            self.file.close()
            raise _damage(path, exc) from None
        if summary is None or summary.statistics is None:
            self.file.close()
            raise BagError(f"{path}: recording was not closed (no MCAP summary: the recorder "
                           "was killed?); `monopod bag recover` writes a closed copy")
        self.summary = summary
        self.types = {cid: summary.schemas[ch.schema_id].name
                      if ch.schema_id in summary.schemas else ""
                      for cid, ch in summary.channels.items()}

    def raw_messages(self, topics: list[str] | None, start_ns: int | None, end_ns: int | None,
                     log_time_order: bool) -> Iterator[BagMessage]:
        try:
            for _, channel, message in self.reader.iter_messages(
                    topics=topics, start_time=start_ns, end_time=end_ns,
                    log_time_order=log_time_order):
                yield BagMessage(channel.topic, self.types[channel.id], message.log_time,
                                 message.publish_time, message.data)
        except _DAMAGE as exc:
            raise _damage(self.path, exc) from None


def message_class(ros_type: str) -> type:
    """The rclpy message class of ``pkg/msg/Type`` (BagError if not installed)."""
    try:
        package, _, name = ros_type.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except (ValueError, ImportError, AttributeError):
        raise BagError(f"message type {ros_type} is not installed, cannot decode it") from None


class BagReader:
    """Random-access reader of one complete bag, single-file or split (several ``.mcap``).

    Parameters
    ----------
    bag : str or Path
        Bag directory (with or without ``metadata.yaml``) or ``.mcap`` file.
    """

    def __init__(self, bag: str | Path) -> None:
        self.bag_path = Path(bag)
        self.paths = bag_files(bag)
        self.path = self.paths[0] if len(self.paths) == 1 else self.bag_path
        self.metadata_info = (read_metadata(self.bag_path)
                              if (self.bag_path / "metadata.yaml").is_file() else None)
        self._files: list[_McapFile] = []
        try:
            for p in self.paths:
                self._files.append(_McapFile(p))
        except BagError:
            self.close()
            raise
        self._summary = self._files[0].summary  # first file's (tests read its chunk index)
        self._classes: dict[str, type] = {}

    # -- summary -------------------------------------------------------------------------------

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topics by name with type, offered QoS, type hash and message count (all files)."""
        meta_qos = topic_qos_from_metadata(self.metadata_info)
        out: dict[str, TopicInfo] = {}
        for f in self._files:
            counts = f.summary.statistics.channel_message_counts
            for cid, ch in f.summary.channels.items():
                if ch.topic not in out:
                    # The channel's own QoS first (what the MCAP says), else metadata.yaml's.
                    qos = parse_profiles(ch.metadata.get("offered_qos_profiles")) \
                        or meta_qos.get(ch.topic, [])
                    out[ch.topic] = TopicInfo(ch.topic, f.types[cid], qos,
                                              ch.metadata.get("topic_type_hash", ""), 0)
                out[ch.topic].message_count += counts.get(cid, 0)
        return out

    @property
    def message_count(self) -> int:
        """Total number of messages."""
        return sum(f.summary.statistics.message_count for f in self._files)

    @property
    def start_ns(self) -> int:
        """Earliest log time [ns]."""
        starts = [f.summary.statistics.message_start_time for f in self._files
                  if f.summary.statistics.message_count]
        return min(starts, default=0)

    @property
    def end_ns(self) -> int:
        """Latest log time [ns]."""
        return max((f.summary.statistics.message_end_time for f in self._files
                    if f.summary.statistics.message_count), default=0)

    @property
    def size_bytes(self) -> int:
        """Size of the MCAP file(s) [bytes]."""
        return sum(p.stat().st_size for p in self.paths)

    def schema_text(self, ros_type: str) -> str:
        """Stored message definition of a type."""
        for f in self._files:
            for schema in f.summary.schemas.values():
                if schema.name == ros_type:
                    return schema.data.decode()
        raise BagError(f"{self.path}: no schema for {ros_type}")

    def bag_metadata(self) -> dict[str, Any] | None:
        """The ``serialized_metadata`` of the ``rosbag2`` metadata record, if any."""
        f = self._files[0]
        try:
            for record in f.reader.iter_metadata():
                if record.name == "rosbag2" and "serialized_metadata" in record.metadata:
                    return yaml12.load(record.metadata["serialized_metadata"])
        except _DAMAGE + (yaml.YAMLError,) as exc:
            raise _damage(f.path, exc) from None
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
            known = {ch.topic for f in self._files for ch in f.summary.channels.values()}
            missing = sorted(set(wanted) - known)
            if missing:
                raise BagError(f"{self.path}: no topic {', '.join(missing)} in the bag")
        streams = [f.raw_messages(wanted, start_ns, end_ns, log_time_order)
                   for f in self._files]
        if len(streams) == 1:
            yield from streams[0]
        elif log_time_order:
            # Split files follow each other in time, but a merge costs little and is exact.
            yield from heapq.merge(*streams, key=lambda m: m.log_time_ns)
        else:
            yield from itertools.chain(*streams)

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

    def verify(self) -> None:
        """Check every chunk CRC and the data and summary CRCs of every file.

        Raises
        ------
        BagError
            One line naming the first damaged chunk (index, offset, log-time range).
        """
        for f in self._files:
            try:
                report = scan(f.path)
            except (OSError, ValueError) as exc:
                raise BagError(f"{f.path}: {exc}") from None
            problem = report.problem(self.start_ns)
            if problem is not None:
                raise BagError(f"{f.path}: {problem}")

    def close(self) -> None:
        """Close the file(s)."""
        for f in self._files:
            f.file.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- salvage -------------------------------------------------------------------------------

@dataclass(frozen=True)
class RecoverResult:
    """Outcome of :func:`recover`: what was saved and, exactly, what was not."""

    path: Path
    message_count: int
    complete_source: bool               # closed by its writer and undamaged: nothing lost
    closed_source: bool                 # had a summary (False: the recorder was killed)
    chunks_total: int                   # chunks (and unreadable regions) found
    lost_chunks: tuple[ChunkReport, ...]  # damaged chunks, unreadable regions
    lost_messages: int | None           # None: not known (a lost chunk without its index)
    expected_messages: int | None       # the source's own count, when it had statistics
    start_ns: int | None                # first recovered log time, for relative times
    end_ns: int | None                  # last recovered log time
    notes: tuple[str, ...] = ()
    chunks_kept: int = 0                # intact chunks copied
    indexed_messages: int | None = None  # messages by the chunk index (the chunks' own
    #                                      records, or the message indexes of damaged ones)

    def report(self) -> str:
        """One line for the user: what was recovered, what was lost, never "complete" if not."""
        head = (f"recovered {self.message_count} messages into {self.path}: kept "
                f"{self.chunks_kept} of {self.chunks_total} chunks"
                + (f", {self.message_count} of {self.indexed_messages} messages by the chunk "
                   f"index" if self.indexed_messages is not None else ""))
        if self.complete_source:
            return f"{head}; source was complete and undamaged: nothing lost"
        parts = []
        if self.lost_chunks:
            named = ", ".join(describe(c, self.start_ns) for c in self.lost_chunks[:3])
            more = f" and {len(self.lost_chunks) - 3} more" if len(self.lost_chunks) > 3 else ""
            parts.append(f"source was damaged: lost {len(self.lost_chunks)} of "
                         f"{self.chunks_total} chunks: {named}{more}")
        if self.lost_messages is not None and self.expected_messages:
            parts.append(f"{self.lost_messages} of {self.expected_messages} messages lost "
                         f"({100.0 * self.lost_messages / self.expected_messages:.2f} %)")
        elif self.lost_messages is not None and self.lost_chunks:
            parts.append(f"{self.lost_messages} messages lost in them")
        elif self.lost_chunks:
            parts.append("their message count is unknown (indexes destroyed)")
        if not self.closed_source:
            last = "" if self.end_ns is None or self.start_ns is None else \
                f" (after log time +{(self.end_ns - self.start_ns) / 1e9:.3f} s)"
            parts.append("source was not closed (recorder killed?): every chunk it wrote is "
                         f"recovered; the chunk open at the kill{last} was never written")
        parts.extend(self.notes)
        return "; ".join([head] + parts)


def recover(bag: str | Path, out: str | Path | None = None) -> RecoverResult:
    """Copy every intact chunk of a damaged or unfinished bag into a new, closed bag.

    Every chunk whose CRC (or, without one, structure) checks out is copied, also those after
    a damaged one (:mod:`monopod_bag.scan` resynchronises on the next chunk).

    Parameters
    ----------
    bag : str or Path
        Damaged bag directory or ``.mcap`` file; a split bag's files are joined.
    out : str or Path, optional
        New bag directory; default ``<bag>_recovered`` next to the source.

    Returns
    -------
    RecoverResult
        Where the new bag is, how many messages it holds and what was lost.
    """
    srcs = bag_files(bag)
    reports = []
    for src in srcs:
        try:
            reports.append(scan(src, lenient=True))
        except ValueError as exc:
            raise BagError(f"{src}: {exc}, nothing to recover") from None
        except OSError as exc:
            raise BagError(f"{src}: cannot read ({exc.strerror})") from None
    bag_dir = Path(bag) if Path(bag).is_dir() else srcs[0].with_suffix("")
    dest = Path(out) if out is not None else bag_dir.with_name(bag_dir.name + "_recovered")
    meta_qos: dict[str, list[dict[str, Any]]] = {}
    if (bag_dir / "metadata.yaml").is_file():
        try:
            meta_qos = topic_qos_from_metadata(read_metadata(bag_dir))
        except BagError:
            pass  # a damaged metadata.yaml is one of the things recover repairs
    start = end = None
    notes: list[str] = []
    undefined = 0
    with BagWriter(dest) as writer:
        for src, report in zip(srcs, reports):
            # The chunks' own schema and channel records first; the summary's copies only
            # for topics no intact chunk defines (their first chunk was the damaged one),
            # and only if they are sane: a damaged summary must not cost intact chunks.
            fallback_schemas = {i: s for i, s in report.summary_schemas.items() if _sane(s)}
            fallback_channels = {i: c for i, c in report.summary_channels.items()
                                 if c.topic.startswith("/") and c.topic.isprintable()}
            schemas: dict[int, Schema] = {}
            defined: dict[int, Channel] = {}
            channels: dict[int, Channel] = {}
            refused: set[int] = set()
            for record in intact_records(src, report):
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    defined[record.id] = record
                else:
                    cid = record.channel_id
                    if cid not in channels and cid not in refused and not _add_channel(
                            writer, defined.get(cid) or fallback_channels.get(cid),
                            schemas, fallback_schemas, meta_qos, channels):
                        refused.add(cid)
                    if cid not in channels:
                        undefined += 1
                        continue
                    writer.write(channels[cid].topic, record.data,
                                 record.log_time, record.publish_time)
                    start = record.log_time if start is None else min(start, record.log_time)
                    end = record.log_time if end is None else max(end, record.log_time)
            # Topics without a recovered message keep their place in the bag.
            for cid, ch in {**fallback_channels, **defined}.items():
                if cid not in channels and cid not in refused:
                    _add_channel(writer, ch, schemas, fallback_schemas, meta_qos, channels)
        count = writer.message_count
    if undefined:
        notes.append(f"{undefined} messages of intact chunks dropped: their topic's definition "
                     f"(schema or channel) survives nowhere")
    lost = tuple(c for r in reports for c in r.damaged)
    # Closed = finished by its writer (a summary was written), damaged or not.
    closed = all(r.footer is not None and r.footer.summary_start != 0 for r in reports)
    chunks = [c for r in reports for c in r.chunks]
    indexed = sum(c.message_count for c in chunks) \
        if all(c.message_count is not None for c in chunks) else None
    # The writer's own count where its summary checks out, else the chunk index's.
    trusted = all(r.closed and r.summary_crc_ok is not False for r in reports)
    expected = sum(r.statistics.message_count for r in reports) if trusted else indexed
    if expected is not None:
        lost_messages: int | None = expected - count
    elif all(c.message_count is not None for c in lost):
        lost_messages = sum(c.message_count for c in lost) + undefined
    else:
        lost_messages = None
    notes.extend(f"{r.path.name}: {r.problem(start)}" for r in reports
                 if (not r.magic_ok or not r.damaged and r.footer is not None)
                 and r.problem(start) is not None)
    complete = closed and not lost and not notes and lost_messages == 0
    return RecoverResult(dest, count, complete, closed, len(chunks), lost, lost_messages,
                         expected, start, end, tuple(notes), len(chunks) - len(lost), indexed)


def _sane(schema: Schema) -> bool:
    """Whether a schema record (from a summary whose CRC may have failed) is usable."""
    try:
        schema.data.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return _TYPE_NAME.match(schema.name) is not None


def _add_channel(writer: BagWriter, record: Channel | None, schemas: dict[int, Schema],
                 fallback_schemas: dict[int, Schema], meta_qos: dict[str, list[dict[str, Any]]],
                 channels: dict[int, Channel]) -> bool:
    """Add ``record``'s topic to the new bag; False if it cannot be (no usable definition)."""
    if record is None:
        return False
    if record.id in channels:
        return True
    schema = schemas.get(record.schema_id) or fallback_schemas.get(record.schema_id)
    if schema is None:
        return False  # schemaless channels cannot be decoded by ROS tools
    try:
        definition = schema.data.decode("utf-8")
        qos = parse_profiles(record.metadata.get("offered_qos_profiles")) \
            or meta_qos.get(record.topic, [])
        writer.add_topic(record.topic, schema.name, definition=definition, offered_qos=qos,
                         type_hash=record.metadata.get("topic_type_hash", ""))
    except (BagError, *_DAMAGE):
        return False
    channels[record.id] = record
    return True
