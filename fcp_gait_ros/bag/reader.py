"""BagReader: read ros2 MCAP bags (ours, rosbag2's, anyone's) through the ``mcap`` library.

A complete file is read by ``mcap``'s ``SeekingReader`` (summary, chunk index, log-time
order, chunk CRCs); the summary CRC, which ``mcap`` does not check, is checked here.  A file
without a footer (a killed recorder, a full disk) cannot be opened by ``mcap``: the recovery
scan (:meth:`BagReader._scan`, the one part written here) walks its records with ``mcap``'s
``StreamReader`` up to the partial record the interrupted write left, keeps every complete
chunk whose CRC matches, says in :attr:`BagReader.warnings` what was lost and builds the
chunk index that the same ``SeekingReader`` then reads; :func:`recover` rewrites such a file
complete.  Problems raise the named exceptions of :mod:`fcp_gait_ros.bag.errors`.
"""
from __future__ import annotations

import heapq
import io
import logging
import os
import re
import struct
import zlib
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from re import Pattern
from typing import Any, NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.summary import Summary

from fcp_gait_ros.bag.errors import (
    BagError,
    BagNotFoundError,
    CorruptBagError,
    MissingTypesError,
    NotMcapError,
    TruncatedBagError,
    UnknownTypeError,
    UnsupportedBagError,
)
from fcp_gait_ros.bag.schema import get_message_class
from fcp_gait_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
from fcp_gait_ros.bag.writer import Attachment as _Att

__all__ = ["BagReader", "BagMessage", "TopicInfo", "RecoverReport", "recover", "MAGIC"]

_log = logging.getLogger("fcp_gait_ros.bag.reader")

MAGIC = b"\x89MCAP0\r\n"
_RECORD = struct.Struct("<BQ")                # opcode, length: the head of every record
_FOOTER = struct.Struct("<BQQQI")             # opcode, length, summary start, offsets, CRC


class BagMessage(NamedTuple):
    """One message as stored: CDR bytes, times in ns."""
    topic: str
    type: str
    log_time: int
    publish_time: int
    data: bytes
    channel_id: int


@dataclass
class TopicInfo:
    """One topic (channel) of a bag."""
    topic: str
    type: str
    channel_id: int
    message_count: int
    message_encoding: str
    offered_qos_profiles: str
    type_hash: str

    @property
    def installed(self) -> bool:
        """True if the topic's message type is installed here (it can be played, decoded)."""
        try:
            return get_message_class(self.type) is not None
        except UnknownTypeError:
            return False


@dataclass
class RecoverReport:
    source: Path
    destination: Path
    message_count: int
    chunk_count: int
    source_complete: bool
    warnings: list[str]


def _why(err: Exception) -> str:
    return " ".join(str(err).split()) or type(err).__name__


class _Indexed(SeekingReader):
    """``mcap``'s SeekingReader over a given summary: the file's own (checked) or the one
    the recovery scan built."""

    def __init__(self, stream, summary: Summary):
        stream.seek(0)
        super().__init__(stream, validate_crcs=True)
        self._given = summary

    def get_summary(self) -> Summary:
        return self._given


class BagReader:
    """Open a bag for reading; raises at once if the file cannot be used.

    A file without a summary is read through the recovery scan (``allow_incomplete=False``
    makes that an error).  ``skip_damaged_chunks=True`` (``recover``) checks every chunk at
    open and leaves out the damaged ones with a warning.  A context manager.
    """

    def __init__(self, path: str | os.PathLike, *, allow_incomplete: bool = True, skip_damaged_chunks: bool = False):
        self.path = Path(path)
        self.warnings: list[str] = []
        if not self.path.exists():
            raise BagNotFoundError(f"no such file: {self.path}")
        if self.path.is_dir():
            raise NotMcapError(f"{self.path} is a directory, not an MCAP file "
                               "(for a rosbag2 directory, pass its .mcap file)")
        try:
            self._f = open(self.path, "rb")
        except OSError as err:
            raise BagError(f"cannot open {self.path}: {err.strerror}") from None
        try:
            self._open(allow_incomplete, skip_damaged_chunks)
        except BaseException:
            self._f.close()
            raise

    def _head(self, offset: int) -> tuple[int, int]:
        """(opcode, length) of the record at ``offset`` (zeros past the end of the file)."""
        self._f.seek(offset)
        return _RECORD.unpack(self._f.read(_RECORD.size).ljust(_RECORD.size, b"\0"))

    def _open(self, allow_incomplete: bool, skip_damaged: bool) -> None:
        self.size = os.fstat(self._f.fileno()).st_size
        head = self._f.read(len(MAGIC))
        if not head:
            raise NotMcapError(f"{self.path} is empty, not an MCAP file")
        if head != MAGIC and MAGIC.startswith(head):
            raise TruncatedBagError(f"{self.path} is truncated: it ends inside the MCAP magic ({self.size} bytes)")
        if head != MAGIC:
            raise NotMcapError(f"{self.path} is not an MCAP file (bad magic)")
        op, length = self._head(len(MAGIC))
        data_start = len(MAGIC) + _RECORD.size + length
        if self.size < len(MAGIC) + _RECORD.size or data_start > self.size:
            raise TruncatedBagError(f"{self.path} is truncated: it ends inside its header record ({self.size} bytes)")
        try:
            if op != Opcode.HEADER:
                raise ValueError(f"the first record is not a header (opcode {op:#x})")
            self.header = Header.read(ReadDataStream(io.BytesIO(self._f.read(length))))
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable header record ({_why(err)})") from None
        if self.header.profile != "ros2":
            raise UnsupportedBagError(f"{self.path}: MCAP profile is {self.header.profile!r}, not 'ros2'")
        self.complete, self._loose, self._scanned = False, [], None
        footer = summary = None
        try:
            footer = self._footer(data_start)
            summary = self._summary(footer) if footer is not None and footer.summary_start else None
        except CorruptBagError as err:
            if not skip_damaged:
                raise
            self.warnings.append(f"{err}; reading the data section record by record")
            footer = None
        if summary is not None:
            self.complete = True
            if summary.statistics is None or (summary.statistics.message_count and not summary.chunk_indexes):
                summary = self._scan(strict=True)   # no statistics, no chunks: walk to count
            elif skip_damaged:
                summary.chunk_indexes = [ci for ci in summary.chunk_indexes if self._undamaged(ci)]
        elif footer is None and not allow_incomplete:
            raise TruncatedBagError(f"{self.path} has no footer: the recording was interrupted "
                                    "(fcp-bag recover rewrites it complete)")
        else:
            summary = self._scan(strict=footer is not None and not skip_damaged, interrupted=footer is None)
        self.summary, self.schemas, self.channels = summary, summary.schemas, summary.channels
        self.statistics: Statistics = summary.statistics
        self._mcap = _Indexed(self._f, summary)

    def _footer(self, data_start: int) -> Footer | None:
        """The footer, or None if the file does not end with one (an interrupted write)."""
        self._footer_start = start = self.size - _FOOTER.size - len(MAGIC)
        if start < data_start:
            return None
        self._f.seek(start)
        tail = self._f.read()
        if tail[_FOOTER.size:] != MAGIC:
            return None
        op, length, summary_start, offsets, crc = _FOOTER.unpack_from(tail)
        if (op, length) != (Opcode.FOOTER, _FOOTER.size - _RECORD.size):
            raise CorruptBagError(f"{self.path} is corrupted: bad footer record")
        if summary_start and not data_start <= summary_start <= start:
            raise CorruptBagError(f"{self.path} is corrupted: footer points outside the file")
        return Footer(summary_start=summary_start, summary_offset_start=offsets, summary_crc=crc)

    def _summary(self, footer: Footer) -> Summary:
        """The summary section as ``mcap`` reads it, after checking its CRC (which covers
        the summary and the footer up to the CRC field) and what it points to."""
        self._f.seek(footer.summary_start)
        covered = self._f.read(self._footer_start + _FOOTER.size - 4 - footer.summary_start)
        if footer.summary_crc and zlib.crc32(covered) != footer.summary_crc:
            raise CorruptBagError(f"{self.path} is corrupted: summary CRC mismatch "
                                  "(fcp-bag recover may salvage its messages)")
        try:
            self._f.seek(0)
            summary = SeekingReader(self._f).get_summary()
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable summary ({_why(err)})") from None
        missing = [ch.topic for ch in summary.channels.values() if ch.schema_id and ch.schema_id not in summary.schemas]
        if missing:
            raise CorruptBagError(f"{self.path} is corrupted: channel {missing[0]} refers to a missing schema")
        if any(ci.chunk_start_offset + ci.chunk_length > footer.summary_start for ci in summary.chunk_indexes):
            raise CorruptBagError(f"{self.path} is corrupted: chunk index points outside the data section")
        return summary

    def _breakup(self, offset: int, chunk: Chunk | None = None) -> list:
        """The records of the chunk at ``offset`` (read unless given), CRC checked."""
        try:
            if chunk is None:
                self._f.seek(offset + _RECORD.size)
                chunk = Chunk.read(ReadDataStream(self._f))
            return breakup_chunk(chunk, validate_crc=True)
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: the chunk at byte {offset} is "
                                  f"damaged ({_why(err)})") from None

    def _undamaged(self, ci: ChunkIndex) -> bool:
        try:
            self._breakup(ci.chunk_start_offset)
            return True
        except CorruptBagError as err:
            self.warnings.append(f"{err}; chunk skipped")
            return False

    def _scan(self, strict: bool, interrupted: bool = False) -> Summary:
        """The recovery scan: walk the records with ``mcap``'s StreamReader up to the first
        incomplete one; a summary of what is readable (chunk index included)."""
        summary, meta, attachments, counts = Summary(), [], [], {}
        records = StreamReader(self._f, emit_chunks=True).records
        self._f.seek(0)
        pos = end = 0
        rec = None
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception as err:            # the partial record of an interrupted write
                op, length = self._head(pos)
                if pos + _RECORD.size + length > self.size:
                    break
                text = f"{self.path} is corrupted at byte {pos}: unreadable record ({_why(err)})"
                if strict:
                    raise CorruptBagError(text) from None
                self.warnings.append(text + "; the rest of the file was ignored")
                break
            start, pos = pos, self._f.tell()
            if isinstance(rec, (DataEnd, Footer)):
                end = pos if isinstance(rec, DataEnd) else start
                break
            end = pos
            inner = [rec]
            if isinstance(rec, Chunk):
                try:
                    inner = self._breakup(start, rec)
                except CorruptBagError as err:
                    if strict:
                        raise
                    self.warnings.append(f"{err}; chunk skipped")
                    continue
                ids = {m.channel_id: 0 for m in inner if isinstance(m, Message)}
                summary.chunk_indexes.append(ChunkIndex(
                    message_start_time=rec.message_start_time, message_end_time=rec.message_end_time,
                    chunk_start_offset=start, chunk_length=pos - start, message_index_offsets=ids,
                    message_index_length=0, compression=rec.compression,
                    compressed_size=len(rec.data), uncompressed_size=rec.uncompressed_size))
            elif isinstance(rec, Message):
                self._loose.append(rec)
            for r in inner:
                if isinstance(r, Message):
                    counts[r.channel_id] = counts.get(r.channel_id, 0) + 1
                elif isinstance(r, (Schema, Channel)):
                    (summary.schemas if isinstance(r, Schema) else summary.channels).setdefault(r.id, r)
                elif isinstance(r, (Metadata, Attachment)):
                    (meta if isinstance(r, Metadata) else attachments).append(r)
        if not (summary.channels or summary.chunk_indexes or self._loose or isinstance(rec, DataEnd)):
            raise TruncatedBagError(f"{self.path} is truncated at byte {end}: no complete chunk, no channel")
        if interrupted:
            self.warnings.insert(0, (
                f"{self.path} has no summary (recording interrupted?): read {sum(counts.values())} "
                f"messages in {len(summary.chunk_indexes)} complete chunk(s); {self.size - end} "
                "bytes after the last complete record were ignored; 'fcp-bag recover' rewrites it complete"))
        self._loose.sort(key=lambda m: m.log_time)
        times = [t for c in summary.chunk_indexes if c.message_index_offsets
                 for t in (c.message_start_time, c.message_end_time)] + [m.log_time for m in self._loose]
        summary.statistics = Statistics(
            message_count=sum(counts.values()), schema_count=len(summary.schemas),
            channel_count=len(summary.channels), attachment_count=len(attachments),
            metadata_count=len(meta), chunk_count=len(summary.chunk_indexes),
            message_start_time=min(times, default=0), message_end_time=max(times, default=0),
            channel_message_counts=counts)
        self._scanned = {"metadata": meta, "attachment": attachments}
        return summary

    # -- queries ------------------------------------------------------------------------
    start_time = property(lambda self: self.statistics.message_start_time, doc="first log time [ns]")
    end_time = property(lambda self: self.statistics.message_end_time, doc="last log time [ns]")
    message_count = property(lambda self: self.statistics.message_count)
    duration = property(lambda self: self.end_time - self.start_time if self.message_count else 0,
                        doc="last minus first log time [ns], 0 without messages")

    def topics(self) -> dict[str, TopicInfo]:
        """topic -> TopicInfo, sorted by topic name."""
        out = {}
        counts = self.statistics.channel_message_counts
        for cid, ch in sorted(self.channels.items(), key=lambda kv: kv[1].topic):
            schema = self.schemas.get(ch.schema_id)
            out[ch.topic] = TopicInfo(
                topic=ch.topic, type=schema.name if schema else "", channel_id=cid, message_count=counts.get(cid, 0),
                message_encoding=ch.message_encoding, offered_qos_profiles=ch.metadata.get("offered_qos_profiles", ""),
                type_hash=ch.metadata.get("topic_type_hash", ""))
        return out

    def _records(self, what: str, read: Callable[[], Iterator]) -> list:
        if self._scanned is not None:          # the scan kept them (there are no indexes)
            return self._scanned[what]
        try:
            return list(read())
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable {what} record ({_why(err)})") from None

    def metadata(self) -> dict[str, dict[str, str]]:
        """name -> key/value map of every metadata record (a repeated name: the last)."""
        return {m.name: dict(m.metadata) for m in self._records("metadata", self._mcap.iter_metadata)}

    def attachments(self) -> list[tuple[str, str, int]]:
        """(name, media type, size) of every attachment."""
        if self.summary.attachment_indexes:
            return [(a.name, a.media_type, a.data_size) for a in self.summary.attachment_indexes]
        return [(a.name, a.media_type, len(a.data)) for a in self._records("attachment", self._mcap.iter_attachments)]

    def attachment(self, name: str) -> bytes:
        for a in self._records("attachment", self._mcap.iter_attachments):
            if a.name == name:
                return a.data
        raise KeyError(name)

    def verify(self) -> None:
        """Decompress every chunk and check its CRC (CorruptBagError on the first bad one)."""
        for ci in self.summary.chunk_indexes:
            self._breakup(ci.chunk_start_offset)

    # -- messages -----------------------------------------------------------------------
    def topic_names(self, topics: Iterable[str] | str | Pattern | None = None) -> list[str]:
        """The bag's topics that ``topics`` selects: names, one name, a compiled regex
        (``re.search``), or None for all."""
        names = sorted({ch.topic for ch in self.channels.values()})
        if topics is None:
            return names
        if isinstance(topics, re.Pattern):
            return [t for t in names if topics.search(t)]
        wanted = {topics} if isinstance(topics, str) else set(topics)
        return [t for t in names if t in wanted]

    def time_range(self, start: float | None = None, duration: float | None = None,
                   ) -> tuple[int | None, int | None]:
        """Seconds from the bag's first message (start) and a duration -> [t0, t1) in ns."""
        t0 = None if start is None else self.start_time + int(round(start * 1e9))
        return t0, None if duration is None else (self.start_time if t0 is None else t0) + int(round(duration * 1e9))

    def messages(self, topics: Iterable[str] | str | Pattern | None = None, *,
                 start: float | None = None, duration: float | None = None,
                 start_time: int | None = None, end_time: int | None = None,
                 log_time_order: bool = True) -> Iterator[BagMessage]:
        """Messages in log-time order (ties: file order), or in file order.

        ``topics`` as :meth:`topic_names`; ``start``/``duration``: seconds relative to the
        bag's first message, or absolute ``start_time`` (inclusive) / ``end_time``
        (exclusive) in ns.  Raises CorruptBagError when a damaged chunk is reached."""
        if start is not None or duration is not None:
            start_time, end_time = self.time_range(start, duration)
        names = self.topic_names(topics)
        if not names:
            return
        found: Iterable = ()
        if self.summary.chunk_indexes:          # (else mcap would read the whole file linearly)
            found = self._mcap.iter_messages(names, log_time_order=log_time_order,
                                             starting_at=start_time, ending_before=end_time)
        loose = [(self.schemas.get(self.channels[m.channel_id].schema_id),
                  self.channels[m.channel_id], m) for m in self._loose if self.channels[m.channel_id].topic in names
                 and (start_time is None or m.log_time >= start_time) and (end_time is None or m.log_time < end_time)]
        if loose:
            found = heapq.merge(found, loose, key=lambda t: t[2].log_time)
        try:
            for schema, ch, m in found:
                yield BagMessage(ch.topic, schema.name if schema else "", m.log_time, m.publish_time, m.data, ch.id)
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: a chunk is damaged ({_why(err)})") from None

    def decoded(self, topics=None, *, warn: Callable[[str], None] | None = None, **kw,
                ) -> Iterator[tuple[BagMessage, Any]]:
        """(BagMessage, deserialised message) pairs; topics whose type is not installed are
        skipped with one warning each; MissingTypesError if no selected topic is decodable."""
        from rclpy.serialization import deserialize_message  # rclpy only for this method
        infos, classes = self.topics(), {}
        selected = self.topic_names(topics)
        for topic in selected:
            try:
                classes[topic] = get_message_class(infos[topic].type)
            except UnknownTypeError as err:
                (warn or _log.warning)(f"skipping {topic}: {err}")
        if selected and not classes:
            raise MissingTypesError(f"{self.path}: none of the selected topics has an installed message type")
        for m in self.messages(list(classes), **kw):
            yield m, deserialize_message(m.data, classes[m.topic])

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def recover(src: str | os.PathLike, dst: str | os.PathLike, *, overwrite: bool = False,
            chunk_size: int | None = None) -> RecoverReport:
    """Rewrite a bag (typically one without summary: a killed recorder) as a complete,
    indexed file: every message of every complete, undamaged chunk, in log-time order, with
    the original schemas, channels (QoS and type-hash metadata), metadata records and
    attachments.  Damaged chunks are skipped with a warning.  ``dst`` must differ from
    ``src``."""
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.exists() and os.path.samefile(src, dst):
        raise BagError(f"recover: the output must be another file than {src}")
    with BagReader(src, allow_incomplete=True, skip_damaged_chunks=True) as reader, \
            BagWriter(dst, None, (), chunk_size=chunk_size or DEFAULT_CHUNK_SIZE, flush_interval=None,
                      overwrite=overwrite, metadata_name=None) as writer:
        for name, data in reader.metadata().items():
            writer.add_metadata(name, data, verbatim=True)
        for name, media, _size in reader.attachments():
            writer.add_attachment(_Att(name, reader.attachment(name), media))
        ids: dict[int, int] = {}
        for cid, ch in sorted(reader.channels.items()):
            schema = reader.schemas.get(ch.schema_id)
            if schema is None:
                reader.warnings.append(f"{src}: channel {ch.topic} has no schema; skipped")
                continue
            ids[cid] = writer.add_topic(
                ch.topic, schema.name, qos_profiles=ch.metadata.get("offered_qos_profiles", ""),
                type_hash=ch.metadata.get("topic_type_hash", ""), schema_text=schema.data.decode("utf-8", "replace"),
                schema_encoding=schema.encoding, message_encoding=ch.message_encoding)
        for m in reader.messages([reader.channels[c].topic for c in ids]):
            writer.write(ids[m.channel_id], m.data, m.log_time, m.publish_time)
    with BagReader(dst) as out:
        return RecoverReport(src, dst, out.message_count, len(out.summary.chunk_indexes), reader.complete,
                             list(reader.warnings))
