"""Record-level scan of an MCAP file: verify every CRC, find every intact chunk.

``bag info`` and ``bag recover`` need more than the MCAP library's readers give: those stop at
the first bad byte (or trust the summary without checking it). :func:`scan` walks the data
section record by record with the library's own record parsers, checks

* each chunk's CRC of its uncompressed records (and that it decompresses and parses),
* the data section CRC stored in the DataEnd record,
* the summary CRC stored in the Footer,

and, when a record cannot be parsed (a flipped length field, garbage), resynchronises by
searching forward for the next byte that starts a chunk which parses and passes its CRC. The
result lists every chunk with its index, file offset, log-time range and message count (from
the message index records that follow a chunk, so even a damaged chunk's count is known when
its indexes survived), which is what lets ``recover`` say exactly what it lost.

Chunks written without a CRC (``uncompressed_crc == 0``, as rosbag2's C++ writer does by
default) are checked only structurally: decompression and record parsing.
"""
from __future__ import annotations

import mmap
import struct
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Iterator

import zstandard
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, McapRecord, Message, MessageIndex,
                          Metadata, Schema, Statistics)
from mcap.stream_reader import StreamReader, breakup_chunk

MCAP_MAGIC = b"\x89MCAP0\r\n"
_RECORD_HEAD = 9                 # opcode (1 byte) + record length (uint64)
_FOOTER_LEN = _RECORD_HEAD + 20  # summary_start, summary_offset_start (uint64), summary_crc
_CHUNK_MIN = 8 + 8 + 8 + 4 + 4 + 8  # start, end, uncompressed size, crc, "" compression, records
_KNOWN = frozenset(int(op) for op in Opcode)
# Every way the MCAP library and the decompressors report bytes that are not what they claim.
DAMAGE = (McapError, ValueError, struct.error, zlib.error, zstandard.ZstdError, EOFError,
          KeyError, IndexError, MemoryError, UnicodeDecodeError, OverflowError)


@dataclass(frozen=True)
class ChunkReport:
    """One chunk of the data section (or the unreadable region where one was)."""

    index: int                 # position among the chunks of the file (file order, from 0)
    offset: int                # file offset of the record's opcode byte
    length: int                # bytes of the record, opcode and length field included
    start_ns: int | None       # log-time range (None when the chunk header is unreadable)
    end_ns: int | None
    message_count: int | None  # None when unknown (damaged chunk without message indexes)
    error: str | None = None   # None: intact and (if it has one) CRC verified

    @property
    def ok(self) -> bool:
        """Whether the chunk is intact."""
        return self.error is None


@dataclass
class ScanReport:
    """What :func:`scan` found in one MCAP file."""

    path: Path
    size: int
    chunks: list[ChunkReport] = field(default_factory=list)
    footer: Footer | None = None       # None: the file does not end with a footer + magic
    statistics: Statistics | None = None
    data_crc_ok: bool | None = None    # None: no DataEnd, or written without a CRC
    summary_crc_ok: bool | None = None
    trailing_garbage: tuple[int, int] | None = None  # unparseable bytes at the end (from, to)
    metadata: list[Metadata] = field(default_factory=list)
    # Topic definitions repeated in the summary: they name the channels of a file whose
    # first chunk (where the writer put them) is the damaged one.
    summary_schemas: dict[int, Schema] = field(default_factory=dict)
    summary_channels: dict[int, Channel] = field(default_factory=dict)
    magic_ok: bool = True              # False: the header magic is damaged (lenient scan)

    @property
    def damaged(self) -> list[ChunkReport]:
        """The chunks (or unreadable regions) that failed."""
        return [c for c in self.chunks if not c.ok]

    @property
    def closed(self) -> bool:
        """The writer finished the file: footer and summary (with statistics) present."""
        return self.footer is not None and self.footer.summary_start != 0 \
            and self.statistics is not None

    def problem(self, start_ns: int | None = None) -> str | None:
        """One line naming the first damage (times relative to ``start_ns``), or None."""
        bad = self.damaged
        if not self.magic_ok:
            return "header magic damaged; `monopod bag recover` rebuilds the file"
        if bad:
            first = bad[0]
            more = f" (and {len(bad) - 1} more damaged chunks)" if len(bad) > 1 else ""
            return (f"{describe(first, start_ns)} is damaged: {first.error}{more}; "
                    "`monopod bag recover` salvages the intact chunks")
        if self.trailing_garbage is not None:
            a, b = self.trailing_garbage
            return (f"unreadable bytes {a}..{b} after the last intact chunk; "
                    "`monopod bag recover` salvages the intact chunks")
        if self.footer is None:
            return ("truncated bag (no MCAP footer: the recorder was killed or the disk "
                    "filled); `monopod bag recover` salvages the complete chunks")
        if self.data_crc_ok is False:
            return ("data section CRC mismatch outside the chunks (message index or metadata "
                    "records damaged; messages intact); `monopod bag recover` rebuilds them")
        if self.summary_crc_ok is False:
            return ("summary section CRC mismatch (index damaged; messages intact); "
                    "`monopod bag recover` rebuilds it")
        if self.footer.summary_start == 0:
            return ("recording was not closed (recorder killed?): no summary; `monopod bag "
                    "recover` writes a closed copy")
        return None


def describe(chunk: ChunkReport, start_ns: int | None = None) -> str:
    """``chunk 37 (offset 123456, log time +3.400–+3.433 s, 204 messages)``."""
    parts = [f"offset {chunk.offset}"]
    if chunk.start_ns is not None and chunk.end_ns is not None:
        ref = start_ns if start_ns is not None else 0
        sign = "+" if start_ns is not None else ""
        parts.append(f"log time {sign}{(chunk.start_ns - ref) / 1e9:.3f}–"
                     f"{sign}{(chunk.end_ns - ref) / 1e9:.3f} s")
    if chunk.message_count is not None:
        parts.append(f"{chunk.message_count} messages")
    return f"chunk {chunk.index} ({', '.join(parts)})"


def _one_record(buf: memoryview, offset: int, length: int) -> McapRecord | None:
    """Parse the record at ``offset`` with the MCAP library (None for unknown opcodes)."""
    stream = BytesIO(buf[offset:offset + _RECORD_HEAD + length])
    return next(StreamReader(stream, skip_magic=True, emit_chunks=True,
                             record_size_limit=None).records, None)


def _head(buf: memoryview, offset: int) -> tuple[int, int] | None:
    """(opcode, length) of a plausible record at ``offset``: known opcode, fits the file."""
    if offset + _RECORD_HEAD > len(buf):
        return None
    opcode = buf[offset]
    (length,) = struct.unpack_from("<Q", buf, offset + 1)
    if opcode not in _KNOWN or offset + _RECORD_HEAD + length > len(buf):
        return None
    return opcode, length


def _check_chunk(buf: memoryview, offset: int, length: int
                 ) -> tuple[Chunk | None, list[McapRecord], str | None]:
    """(chunk, its inner records, error): a chunk record is all or nothing."""
    if length < _CHUNK_MIN:
        return None, [], "record too short for a chunk"
    try:
        chunk = _one_record(buf, offset, length)
    except DAMAGE as exc:
        return None, [], f"unparseable chunk header ({_reason(exc)})"
    if not isinstance(chunk, Chunk):
        return None, [], "not a chunk"
    try:
        # breakup_chunk decompresses, checks the CRC of the uncompressed bytes, parses.
        return chunk, breakup_chunk(chunk, validate_crc=True), None
    except DAMAGE as exc:
        return chunk, [], _reason(exc)


def _reason(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
    if "crc validation failed" in text:
        return "CRC mismatch"
    return text


def _resync(buf: memoryview, start: int, stop: int) -> int | None:
    """Offset of the next chunk in ``[start, stop)`` that parses and passes its CRC."""
    pos = start
    while True:
        pos = buf.obj.find(bytes([Opcode.CHUNK]), pos, stop)  # buf views an mmap
        if pos == -1:
            return None
        head = _head(buf, pos)
        if head is not None and head[1] >= _CHUNK_MIN:
            chunk, _, error = _check_chunk(buf, pos, head[1])
            # A zero CRC would accept any parseable bytes: also require a record boundary after.
            if error is None and (chunk.uncompressed_crc != 0
                                  or _head(buf, pos + _RECORD_HEAD + head[1]) is not None):
                return pos
        pos += 1


def _read_footer(buf: memoryview) -> Footer | None:
    end = len(buf)
    if end < 2 * len(MCAP_MAGIC) + _FOOTER_LEN or bytes(buf[end - 8:]) != MCAP_MAGIC:
        return None
    offset = end - 8 - _FOOTER_LEN
    if buf[offset] != Opcode.FOOTER:
        return None
    try:
        footer = _one_record(buf, offset, _FOOTER_LEN - _RECORD_HEAD)
    except DAMAGE:
        return None
    return footer if isinstance(footer, Footer) else None


def scan(path: str | Path, lenient: bool = False) -> ScanReport:
    """Walk every record of an MCAP file and check every CRC (module docstring).

    Raises ``ValueError`` if the file does not start with the MCAP magic, unless
    ``lenient`` (salvage): then a damaged magic is noted (``magic_ok``) and the file is
    walked all the same; ValueError only if not one intact chunk is found in it.
    """
    path = Path(path)
    size = path.stat().st_size
    report = ScanReport(path, size)
    with path.open("rb") as f:
        if size == 0:
            raise ValueError("empty file")
        with mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            buf = memoryview(mm)
            try:
                _scan(buf, report, lenient)
            finally:
                buf.release()
    return report


def _scan(buf: memoryview, report: ScanReport, lenient: bool = False) -> None:
    if bytes(buf[:8]) != MCAP_MAGIC:
        if not lenient:
            raise ValueError("not an MCAP file")
        report.magic_ok = False
    footer = _read_footer(buf)
    report.footer = footer
    # The data section ends where the summary (or, without one, the footer) begins; a
    # killed file without footer: at its end.
    if footer is None:
        data_stop = len(buf)
    elif footer.summary_start:
        data_stop = footer.summary_start
    else:
        data_stop = len(buf) - 8 - _FOOTER_LEN
    pos, index = 8, 0
    pending: ChunkReport | None = None  # last chunk, until its message indexes are counted
    counted = 0
    while pos < data_stop:
        head = _head(buf, pos)
        if head is None:
            nxt = _resync(buf, pos + 1, data_stop)
            if pending is not None:
                report.chunks.append(pending)
                pending = None
            if nxt is None:
                if footer is None and _looks_cut(buf, pos):
                    break  # a record cut by the kill: expected, not damage
                report.trailing_garbage = (pos, data_stop)
                break
            report.chunks.append(ChunkReport(index, pos, nxt - pos, None, None, None,
                                             "unreadable bytes (record structure destroyed)"))
            index += 1
            pos = nxt
            continue
        opcode, length = head
        end = pos + _RECORD_HEAD + length
        if opcode == Opcode.MESSAGE_INDEX and pending is not None:
            try:
                record = _one_record(buf, pos, length)
                counted += len(record.records) if isinstance(record, MessageIndex) else 0
                pending = _with_count(pending, counted)
            except DAMAGE:
                pass
            pos = end
            continue
        if pending is not None:
            report.chunks.append(pending)
            pending = None
        if opcode == Opcode.CHUNK:
            chunk, records, error = _check_chunk(buf, pos, length)
            count = sum(isinstance(r, Message) for r in records) if error is None else None
            pending = ChunkReport(index, pos, end - pos,
                                  chunk.message_start_time if chunk else None,
                                  chunk.message_end_time if chunk else None, count, error)
            counted = 0
            index += 1
            if error is not None and _head(buf, end) is None and end < data_stop:
                # The length field itself may be what was hit: look for the next chunk.
                nxt = _resync(buf, pos + 1, data_stop)
                report.chunks.append(pending)
                pending = None
                if nxt is None:
                    report.trailing_garbage = (end, data_stop)
                    break
                pos = nxt
                continue
        elif opcode == Opcode.DATA_END:
            try:
                record = _one_record(buf, pos, length)
                if isinstance(record, DataEnd) and record.data_section_crc != 0:
                    report.data_crc_ok = zlib.crc32(buf[:pos]) == record.data_section_crc
            except DAMAGE:
                report.data_crc_ok = False
            pos = end
            break
        elif opcode == Opcode.METADATA:
            try:
                record = _one_record(buf, pos, length)
                if isinstance(record, Metadata):
                    report.metadata.append(record)
            except DAMAGE:
                pass
        elif opcode == Opcode.FOOTER:
            break
        pos = end
    if pending is not None:
        report.chunks.append(pending)
    if footer is not None and footer.summary_start:
        _check_summary(buf, footer, report)
    if not report.magic_ok and not any(c.ok for c in report.chunks):
        raise ValueError("not an MCAP file (no MCAP magic and no intact chunk)")


def _looks_cut(buf: memoryview, pos: int) -> bool:
    """Whether the bytes at ``pos`` are the start of a known record running past the end."""
    if pos + 1 > len(buf) or buf[pos] not in _KNOWN:
        return False
    if pos + _RECORD_HEAD > len(buf):
        return True
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    return pos + _RECORD_HEAD + length > len(buf)


def _with_count(chunk: ChunkReport, counted: int) -> ChunkReport:
    if chunk.ok:
        return chunk  # counted from its own records
    return ChunkReport(chunk.index, chunk.offset, chunk.length, chunk.start_ns, chunk.end_ns,
                       counted, chunk.error)


def _check_summary(buf: memoryview, footer: Footer, report: ScanReport) -> None:
    footer_offset = len(buf) - 8 - _FOOTER_LEN
    if footer.summary_crc != 0:
        # Summary CRC: from the summary start through the footer's summary_offset_start.
        crc = zlib.crc32(buf[footer.summary_start:footer_offset + _RECORD_HEAD + 16])
        report.summary_crc_ok = crc == footer.summary_crc
    pos = footer.summary_start
    indexes: dict[int, ChunkIndex] = {}
    while pos < footer_offset:
        head = _head(buf, pos)
        if head is None:
            report.summary_crc_ok = False
            return
        try:
            record = _one_record(buf, pos, head[1])
        except DAMAGE:
            report.summary_crc_ok = False
            return
        if isinstance(record, Statistics):
            report.statistics = record
        elif isinstance(record, ChunkIndex):
            indexes[record.chunk_start_offset] = record
        elif isinstance(record, Schema):
            report.summary_schemas[record.id] = record
        elif isinstance(record, Channel):
            report.summary_channels[record.id] = record
        pos += _RECORD_HEAD + head[1]
    # A chunk whose own header was destroyed: its time range is still in the chunk index.
    report.chunks = [ChunkReport(c.index, c.offset, c.length, indexes[c.offset].message_start_time,
                                 indexes[c.offset].message_end_time, c.message_count, c.error)
                     if c.start_ns is None and c.offset in indexes else c
                     for c in report.chunks]


def intact_records(path: str | Path, report: ScanReport | None = None
                   ) -> Iterator[Schema | Channel | Message]:
    """Schemas, channels and messages of every intact chunk (and outside chunks), file order.

    Parameters
    ----------
    path : str or Path
        MCAP file.
    report : ScanReport, optional
        A :func:`scan` of the file (scanned here if not given).
    """
    report = report if report is not None else scan(path)
    good = {c.offset: c for c in report.chunks if c.ok}
    with Path(path).open("rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as mm:
        buf = memoryview(mm)
        try:
            yield from _records(buf, report, good)
        finally:
            buf.release()


def _records(buf: memoryview, report: ScanReport, good: dict[int, ChunkReport]
             ) -> Iterator[Schema | Channel | Message]:
    # Schemas and channels outside chunks (some writers put them there) are taken from the
    # regions between chunks that parse; chunks are taken by the offsets the scan validated.
    stops = sorted(c.offset for c in report.chunks)
    data_stop = report.footer.summary_start if report.footer is not None and \
        report.footer.summary_start else len(buf)
    pos = 8
    for stop in stops + [data_stop]:
        while pos < stop:
            head = _head(buf, pos)
            if head is None or pos + _RECORD_HEAD + head[1] > stop:
                break
            if head[0] in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.MESSAGE):
                try:
                    record = _one_record(buf, pos, head[1])
                except DAMAGE:
                    break
                if isinstance(record, (Schema, Channel, Message)):
                    yield record
            elif head[0] in (Opcode.DATA_END, Opcode.FOOTER):
                break
            pos += _RECORD_HEAD + head[1]
        if stop in good:
            chunk_report = good[stop]
            _, records, _ = _check_chunk(buf, stop, chunk_report.length - _RECORD_HEAD)
            yield from (r for r in records if isinstance(r, (Schema, Channel, Message)))
        if stop != data_stop:
            pos = stop + next(c.length for c in report.chunks if c.offset == stop)
