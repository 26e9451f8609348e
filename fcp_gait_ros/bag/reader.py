"""BagReader: read ros2 MCAP bags (ours, rosbag2's, anyone's), with a recovery path.

* A complete file (footer + summary) is read through its summary: channels, schemas,
  statistics and the chunk index; messages are read chunk by chunk in log-time order.
  The summary CRC and the position of every chunk are checked at open, each chunk's CRC
  when it is read.
* A file without a footer or summary — a recorder killed with ``kill -9``, a full disk —
  is read by walking its records from the start: every chunk that is complete (and whose
  CRC matches) is used, the partial record at the end is ignored, and
  :attr:`BagReader.warnings` says what was lost.  :func:`recover` rewrites such a file as a
  complete, indexed one.
* Problems raise the named exceptions of :mod:`fcp_gait_ros.bag.errors`, each with a
  one-line message: :class:`BagNotFoundError`, :class:`NotMcapError`,
  :class:`TruncatedBagError` (nothing readable: the file ends inside its header),
  :class:`CorruptBagError` (a damaged record or summary), :class:`UnsupportedBagError`.
* :meth:`BagReader.decoded` deserialises with the installed Python types; topics whose type
  is not installed are skipped with one warning each (:class:`MissingTypesError` if none
  of the selected topics can be decoded).
"""
from __future__ import annotations

import io
import logging
import os
import re
import struct
import zlib
from dataclasses import dataclass, field
from heapq import heappop, heappush
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, NamedTuple, Pattern

from mcap.data_stream import ReadDataStream
from mcap.records import (Attachment, Channel, ChunkIndex, Footer, Header, Metadata,
                          Schema, Statistics)

from fcp_gait_ros.bag.errors import (BagError, BagNotFoundError, CorruptBagError,
                                     MissingTypesError, NotMcapError, TruncatedBagError,
                                     UnknownTypeError, UnsupportedBagError)

__all__ = ["BagReader", "BagMessage", "TopicInfo", "BagInfo", "RecoverReport", "recover",
           "open_bag"]

_log = logging.getLogger("fcp_gait_ros.bag.reader")

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK = 1, 2, 3, 4, 5, 6
_OP_MESSAGE_INDEX, _OP_CHUNK_INDEX, _OP_ATTACHMENT, _OP_ATTACHMENT_INDEX = 7, 8, 9, 10
_OP_STATISTICS, _OP_METADATA, _OP_METADATA_INDEX, _OP_SUMMARY_OFFSET, _OP_DATA_END = \
    11, 12, 13, 14, 15
_FOOTER_LEN = 1 + 8 + 20  # opcode, length, body
_REC = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")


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
    topic: str
    type: str
    channel_id: int
    message_count: int
    message_encoding: str
    schema_encoding: str
    offered_qos_profiles: str
    type_hash: str

    @property
    def installed(self) -> bool:
        from fcp_gait_ros.bag.schema import get_message_class
        try:
            get_message_class(self.type)
            return True
        except UnknownTypeError:
            return False


@dataclass
class BagInfo:
    path: Path
    size: int
    profile: str
    library: str
    complete: bool
    message_count: int
    start_time: int
    end_time: int
    chunk_count: int
    compression: list[str]
    topics: list[TopicInfo]
    metadata: dict[str, dict[str, str]]
    attachments: list[tuple[str, str, int]]
    warnings: list[str] = field(default_factory=list)

    @property
    def duration(self) -> int:
        return self.end_time - self.start_time if self.message_count else 0


@dataclass
class _ChunkRef:
    offset: int          # of the chunk record (its opcode byte)
    length: int          # whole record incl. opcode + length
    start: int
    end: int
    counts: dict[int, int]
    compression: str


@dataclass
class RecoverReport:
    source: Path
    destination: Path
    message_count: int
    chunk_count: int
    source_complete: bool
    warnings: list[str]


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


class _Scan:
    """Result of walking a file's records from the start."""

    def __init__(self):
        self.header: Header | None = None
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunks: list[_ChunkRef] = []
        self.loose: list[tuple[int, int, int, int, bytes]] = []  # (log, pub, cid, seq, data)
        self.metadata: list[Metadata] = []
        self.attachments: list[tuple[int, str, str, int]] = []  # offset, name, media, size
        self.data_end = False
        self.end_offset = 0     # where the readable part ends
        self.warnings: list[str] = []


class BagReader:
    """Open a bag for reading.

    ``BagReader(path)`` raises at once if the file cannot be used; a file without a summary
    is read through the recovery scan (``allow_incomplete=False`` makes that an error).
    Use as a context manager or call :meth:`close`.
    """

    def __init__(self, path: str | os.PathLike, *, allow_incomplete: bool = True,
                 skip_damaged_chunks: bool = False):
        self.path = Path(path)
        self.warnings: list[str] = []
        self._skip_damaged = skip_damaged_chunks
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
            self._open(allow_incomplete)
        except BaseException:
            self._f.close()
            raise

    # -- opening ------------------------------------------------------------------------
    def _read_at(self, offset: int, n: int) -> bytes:
        self._f.seek(offset)
        return self._f.read(n)

    def _open(self, allow_incomplete: bool) -> None:
        self.size = os.fstat(self._f.fileno()).st_size
        head = self._read_at(0, 8)
        if len(head) < 8:
            if head and MAGIC.startswith(head):
                raise TruncatedBagError(f"{self.path} is truncated: it ends inside the MCAP "
                                        f"magic ({self.size} bytes)")
            if not head:
                raise NotMcapError(f"{self.path} is empty, not an MCAP file")
            raise NotMcapError(f"{self.path} is not an MCAP file (bad magic)")
        if head != MAGIC:
            raise NotMcapError(f"{self.path} is not an MCAP file (bad magic)")
        rec = self._read_at(8, 9)
        if len(rec) < 9:
            raise TruncatedBagError(f"{self.path} is truncated: it ends inside its header "
                                    f"record ({self.size} bytes)")
        op, length = _REC.unpack(rec)
        if op != _OP_HEADER:
            raise CorruptBagError(f"{self.path} is corrupted: the first record is not a "
                                  f"header (opcode {op:#x})")
        if 17 + length > self.size:
            raise TruncatedBagError(f"{self.path} is truncated: it ends inside its header "
                                    f"record ({self.size} bytes)")
        try:
            self.header = Header.read(ReadDataStream(io.BytesIO(self._read_at(17, length))))
        except Exception:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable header record") \
                from None
        if self.header.profile != "ros2":
            raise UnsupportedBagError(
                f"{self.path}: MCAP profile is {self.header.profile!r}, not 'ros2'")
        self._data_start = 17 + length

        self.complete = False
        try:
            footer = self._read_footer()
            if footer is not None and footer.summary_start != 0:
                self._load_summary(footer)
                self.complete = True
                return
        except CorruptBagError as err:
            if not self._skip_damaged:
                raise
            self.warnings.append(f"{err}; reading the data section record by record")
            footer = None
        # no summary: walk the records
        scan = self._scan(strict=not self._skip_damaged and footer is not None)
        if footer is None:
            if not allow_incomplete:
                raise TruncatedBagError(f"{self.path} has no footer: the recording was "
                                        "interrupted (fcp-bag recover rewrites it complete)")
            lost = self.size - scan.end_offset
            self.warnings.append(
                f"{self.path} has no summary (recording interrupted?): read "
                f"{sum(sum(c.counts.values()) for c in scan.chunks) + len(scan.loose)} "
                f"messages in {len(scan.chunks)} complete chunk(s); {lost} bytes after the "
                "last complete record were ignored; 'fcp-bag recover' rewrites it complete")
        self.warnings.extend(scan.warnings)
        if not scan.channels and not scan.chunks and not scan.loose and not scan.data_end:
            raise TruncatedBagError(f"{self.path} is truncated at byte {scan.end_offset}: "
                                    "no complete chunk, no channel")
        self._from_scan(scan)

    def _read_footer(self) -> Footer | None:
        if self.size < self._data_start + _FOOTER_LEN + 8:
            return None
        tail = self._read_at(self.size - _FOOTER_LEN - 8, _FOOTER_LEN + 8)
        if tail[-8:] != MAGIC:
            return None
        op, length = _REC.unpack_from(tail, 0)
        if op != _OP_FOOTER or length != 20:
            raise CorruptBagError(f"{self.path} is corrupted: bad footer record")
        summary_start, summary_offset_start, crc = struct.unpack_from("<QQI", tail, 9)
        footer = Footer(summary_start=summary_start, summary_offset_start=summary_offset_start,
                        summary_crc=crc)
        footer_start = self.size - _FOOTER_LEN - 8
        if summary_start and not self._data_start <= summary_start <= footer_start:
            raise CorruptBagError(f"{self.path} is corrupted: footer points outside the file")
        self._footer_start = footer_start
        return footer

    def _load_summary(self, footer: Footer) -> None:
        start, end = footer.summary_start, self._footer_start
        data = self._read_at(start, end - start)
        if footer.summary_crc:
            crc = zlib.crc32(data)
            crc = zlib.crc32(struct.pack("<BQQQ", _OP_FOOTER, 20, footer.summary_start,
                                         footer.summary_offset_start), crc)
            if crc != footer.summary_crc:
                raise CorruptBagError(f"{self.path} is corrupted: summary CRC mismatch "
                                      "(fcp-bag recover may salvage its messages)")
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        chunk_indexes: list[ChunkIndex] = []
        self._metadata_offsets: list[tuple[str, int, int]] = []
        self._attachment_index: list[tuple[int, str, str, int]] = []
        statistics: Statistics | None = None
        pos = 0
        try:
            while pos < len(data):
                op, length = _REC.unpack_from(data, pos)
                body = data[pos + 9: pos + 9 + length]
                if len(body) != length:
                    raise ValueError("record runs past the summary")
                stream = ReadDataStream(io.BytesIO(body))
                if op == _OP_SCHEMA:
                    s = Schema.read(stream)
                    self.schemas[s.id] = s
                elif op == _OP_CHANNEL:
                    c = Channel.read(stream)
                    self.channels[c.id] = c
                elif op == _OP_STATISTICS:
                    statistics = Statistics.read(stream)
                elif op == _OP_CHUNK_INDEX:
                    chunk_indexes.append(ChunkIndex.read(stream))
                elif op == _OP_METADATA_INDEX:
                    offset, mlen = struct.unpack_from("<QQ", body, 0)
                    (nlen,) = struct.unpack_from("<I", body, 16)
                    self._metadata_offsets.append(
                        (body[20:20 + nlen].decode("utf-8"), offset, mlen))
                elif op == _OP_ATTACHMENT_INDEX:
                    offset, alen, _lt, _ct, dsize = struct.unpack_from("<QQQQQ", body, 0)
                    (nlen,) = struct.unpack_from("<I", body, 40)
                    name = body[44:44 + nlen].decode("utf-8")
                    (mlen,) = struct.unpack_from("<I", body, 44 + nlen)
                    media = body[48 + nlen:48 + nlen + mlen].decode("utf-8")
                    self._attachment_index.append((offset, name, media, dsize))
                pos += 9 + length
        except Exception as err:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable summary "
                                  f"({_one_line(err) or type(err).__name__})") from None
        self._chunks: list[_ChunkRef] = []
        for ci in chunk_indexes:
            if not (self._data_start <= ci.chunk_start_offset
                    and ci.chunk_start_offset + ci.chunk_length <= footer.summary_start):
                raise CorruptBagError(f"{self.path} is corrupted: chunk index points outside "
                                      "the data section")
            rec = self._read_at(ci.chunk_start_offset, 9)
            if len(rec) < 9 or _REC.unpack(rec) != (_OP_CHUNK, ci.chunk_length - 9):
                raise CorruptBagError(f"{self.path} is corrupted: no chunk at byte "
                                      f"{ci.chunk_start_offset} where the index says one is")
            self._chunks.append(_ChunkRef(ci.chunk_start_offset, ci.chunk_length,
                                          ci.message_start_time, ci.message_end_time,
                                          dict.fromkeys(ci.message_index_offsets, 0),
                                          ci.compression))
        for ch in self.channels.values():
            if ch.schema_id and ch.schema_id not in self.schemas:
                raise CorruptBagError(f"{self.path} is corrupted: channel {ch.topic} refers "
                                      f"to missing schema {ch.schema_id}")
        self._loose: list[tuple[int, int, int, int, bytes]] = []
        if statistics is None:
            # a writer without statistics: count by scanning (no chunk data kept)
            scan = self._scan(strict=True)
            counts: dict[int, int] = {}
            for c in scan.chunks:
                for cid, n in c.counts.items():
                    counts[cid] = counts.get(cid, 0) + n
            for m in scan.loose:
                counts[m[2]] = counts.get(m[2], 0) + 1
            self._loose = scan.loose
            times = [c.start for c in scan.chunks] + [c.end for c in scan.chunks] + \
                    [m[0] for m in scan.loose]
            statistics = Statistics(
                message_count=sum(counts.values()), schema_count=len(self.schemas),
                channel_count=len(self.channels), attachment_count=0, metadata_count=0,
                chunk_count=len(scan.chunks), message_start_time=min(times, default=0),
                message_end_time=max(times, default=0), channel_message_counts=counts)
        elif not chunk_indexes and statistics.message_count:
            scan = self._scan(strict=True)
            self._chunks = scan.chunks
            self._loose = scan.loose
        self.statistics = statistics
        self._scan_metadata: list[Metadata] | None = None

    def _scan(self, strict: bool) -> _Scan:
        """Walk the data section record by record (recovery path)."""
        out = _Scan()
        f = self._f
        pos = self._data_start
        f.seek(pos)
        size = self.size
        while True:
            rec = f.read(9)
            if len(rec) < 9:
                out.end_offset = pos
                break
            op, length = _REC.unpack(rec)
            if pos + 9 + length > size:
                out.end_offset = pos  # partial last record: the interrupted write
                break
            if op == 0 or (0x10 <= op < 0x80):
                msg = (f"{self.path} is corrupted at byte {pos}: invalid record "
                       f"(opcode {op:#x})")
                if strict:
                    raise CorruptBagError(msg)
                out.warnings.append(msg + "; the rest of the file was ignored")
                out.end_offset = pos
                break
            if op == _OP_CHUNK:
                body = f.read(length)
                try:
                    ref, records = self._parse_chunk(pos, body)
                except CorruptBagError as err:
                    if strict:
                        raise
                    out.warnings.append(f"{err}; chunk skipped")
                else:
                    out.chunks.append(ref)
                    for r in records:
                        if isinstance(r, Schema):
                            out.schemas.setdefault(r.id, r)
                        elif isinstance(r, Channel):
                            out.channels.setdefault(r.id, r)
            elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_METADATA, _OP_MESSAGE, _OP_ATTACHMENT):
                body = f.read(length)
                try:
                    stream = ReadDataStream(io.BytesIO(body))
                    if op == _OP_SCHEMA:
                        s = Schema.read(stream)
                        out.schemas.setdefault(s.id, s)
                    elif op == _OP_CHANNEL:
                        c = Channel.read(stream)
                        out.channels.setdefault(c.id, c)
                    elif op == _OP_METADATA:
                        out.metadata.append(Metadata.read(stream))
                    elif op == _OP_MESSAGE:
                        cid, seq, lt, pt = _MSG.unpack_from(body, 0)
                        out.loose.append((lt, pt, cid, seq, bytes(body[22:])))
                    else:
                        a = Attachment.read(stream)
                        out.attachments.append((pos, a.name, a.media_type, len(a.data)))
                except Exception:
                    msg = f"{self.path} is corrupted at byte {pos}: unreadable record"
                    if strict:
                        raise CorruptBagError(msg) from None
                    out.warnings.append(msg + "; skipped")
            elif op == _OP_DATA_END:
                out.data_end = True
                out.end_offset = pos + 9 + length
                break
            elif op == _OP_FOOTER:
                out.end_offset = pos
                break
            else:
                f.seek(length, io.SEEK_CUR)
            pos += 9 + length
            out.end_offset = pos
        out.loose.sort(key=lambda m: m[0])
        return out

    def _parse_chunk(self, offset: int, body: bytes):
        """-> (_ChunkRef, [Schema/Channel records]); CorruptBagError if damaged."""
        try:
            start, end, usize, ucrc, clen = struct.unpack_from("<QQQII", body, 0)
            compression = body[32:32 + clen].decode("utf-8")
            (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
            data = body[40 + clen:40 + clen + dlen]
            if len(data) != dlen:
                raise ValueError
        except Exception:
            raise CorruptBagError(f"{self.path} is corrupted: unreadable chunk at byte "
                                  f"{offset}") from None
        records_data = self._decompress(offset, compression, data, usize, ucrc)
        counts: dict[int, int] = {}
        records = []
        pos, n = 0, len(records_data)
        try:
            while pos < n:
                op, length = _REC.unpack_from(records_data, pos)
                if pos + 9 + length > n:
                    raise ValueError
                if op == _OP_MESSAGE:
                    (cid,) = struct.unpack_from("<H", records_data, pos + 9)
                    counts[cid] = counts.get(cid, 0) + 1
                elif op in (_OP_SCHEMA, _OP_CHANNEL):
                    stream = ReadDataStream(io.BytesIO(records_data[pos + 9:pos + 9 + length]))
                    records.append(Schema.read(stream) if op == _OP_SCHEMA
                                   else Channel.read(stream))
                pos += 9 + length
        except Exception:
            raise CorruptBagError(f"{self.path} is corrupted: bad record inside the chunk at "
                                  f"byte {offset}") from None
        return _ChunkRef(offset, 9 + len(body), start, end, counts, compression), records

    def _decompress(self, offset: int, compression: str, data: bytes, usize: int,
                    ucrc: int) -> bytes:
        try:
            if compression == "zstd":
                import zstandard
                out = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
            elif compression == "lz4":
                import lz4.frame
                out = lz4.frame.decompress(data)
            elif compression == "":
                out = data
            else:
                raise UnsupportedBagError(f"{self.path}: unsupported chunk compression "
                                          f"{compression!r}")
        except BagError:
            raise
        except Exception:
            raise CorruptBagError(f"{self.path} is corrupted: chunk at byte {offset} does not "
                                  f"decompress ({compression})") from None
        if len(out) != usize:
            raise CorruptBagError(f"{self.path} is corrupted: chunk at byte {offset} has "
                                  f"{len(out)} bytes, its record says {usize}")
        if ucrc and zlib.crc32(out) != ucrc:
            raise CorruptBagError(f"{self.path} is corrupted: CRC mismatch in the chunk at "
                                  f"byte {offset}")
        return out

    def _from_scan(self, scan: _Scan) -> None:
        self.schemas = scan.schemas
        self.channels = scan.channels
        self._chunks = scan.chunks
        self._loose = scan.loose
        self._scan_metadata = scan.metadata
        self._metadata_offsets = []
        self._attachment_index = scan.attachments
        counts: dict[int, int] = {}
        for c in scan.chunks:
            for cid, n in c.counts.items():
                counts[cid] = counts.get(cid, 0) + n
        for m in scan.loose:
            counts[m[2]] = counts.get(m[2], 0) + 1
        times = [c.start for c in scan.chunks if c.counts] + \
                [c.end for c in scan.chunks if c.counts] + [m[0] for m in scan.loose]
        self.statistics = Statistics(
            message_count=sum(counts.values()), schema_count=len(scan.schemas),
            channel_count=len(scan.channels), attachment_count=len(scan.attachments),
            metadata_count=len(scan.metadata), chunk_count=len(scan.chunks),
            message_start_time=min(times, default=0), message_end_time=max(times, default=0),
            channel_message_counts=counts)
        missing = {c.schema_id for c in self.channels.values()
                   if c.schema_id and c.schema_id not in self.schemas}
        if missing:
            self.warnings.append(f"{self.path}: schemas {sorted(missing)} are missing")

    # -- queries ------------------------------------------------------------------------
    @property
    def start_time(self) -> int:
        return self.statistics.message_start_time

    @property
    def end_time(self) -> int:
        return self.statistics.message_end_time

    @property
    def message_count(self) -> int:
        return self.statistics.message_count

    def topics(self) -> dict[str, TopicInfo]:
        """topic -> TopicInfo, sorted by topic name."""
        out = {}
        counts = self.statistics.channel_message_counts
        for cid, ch in sorted(self.channels.items(), key=lambda kv: kv[1].topic):
            schema = self.schemas.get(ch.schema_id)
            out[ch.topic] = TopicInfo(
                topic=ch.topic, type=schema.name if schema else "", channel_id=cid,
                message_count=counts.get(cid, 0), message_encoding=ch.message_encoding,
                schema_encoding=schema.encoding if schema else "",
                offered_qos_profiles=ch.metadata.get("offered_qos_profiles", ""),
                type_hash=ch.metadata.get("topic_type_hash", ""))
        return out

    def metadata(self) -> dict[str, dict[str, str]]:
        """name -> key/value map of every metadata record (a repeated name: the last)."""
        if self._scan_metadata is not None:
            return {m.name: dict(m.metadata) for m in self._scan_metadata}
        out = {}
        for name, offset, length in self._metadata_offsets:
            body = self._read_at(offset, length)
            try:
                op, rlen = _REC.unpack_from(body, 0)
                if op != _OP_METADATA:
                    raise ValueError
                m = Metadata.read(ReadDataStream(io.BytesIO(body[9:9 + rlen])))
            except Exception:
                raise CorruptBagError(f"{self.path} is corrupted: unreadable metadata record "
                                      f"{name!r}") from None
            out[m.name] = dict(m.metadata)
        return out

    def attachments(self) -> list[tuple[str, str, int]]:
        """(name, media type, size) of every attachment."""
        return [(name, media, size) for _, name, media, size in self._attachment_index]

    def attachment(self, name: str) -> bytes:
        for offset, n, _media, _size in self._attachment_index:
            if n == name:
                op, length = _REC.unpack(self._read_at(offset, 9))
                a = Attachment.read(ReadDataStream(io.BytesIO(self._read_at(offset + 9, length))))
                return a.data
        raise KeyError(name)

    def info(self) -> BagInfo:
        topics = list(self.topics().values())
        return BagInfo(
            path=self.path, size=self.size, profile=self.header.profile,
            library=self.header.library, complete=self.complete,
            message_count=self.message_count, start_time=self.start_time,
            end_time=self.end_time, chunk_count=len(self._chunks),
            compression=sorted({c.compression or "none" for c in self._chunks}),
            topics=topics, metadata=self.metadata(), attachments=self.attachments(),
            warnings=list(self.warnings))

    def verify(self) -> None:
        """Decompress every chunk and check its CRC (CorruptBagError on the first bad one)."""
        for ref in self._chunks:
            body = self._read_at(ref.offset + 9, ref.length - 9)
            self._parse_chunk(ref.offset, body)

    # -- messages -----------------------------------------------------------------------
    def _select_channels(self, topics) -> set[int]:
        if topics is None:
            return set(self.channels)
        if isinstance(topics, str):
            topics = [topics]
        if isinstance(topics, re.Pattern):
            return {cid for cid, ch in self.channels.items() if topics.search(ch.topic)}
        wanted = set(topics)
        return {cid for cid, ch in self.channels.items() if ch.topic in wanted}

    def time_range(self, start: float | None = None, duration: float | None = None,
                   ) -> tuple[int | None, int | None]:
        """Seconds from the bag's first message (start) and a duration -> [t0, t1) in ns."""
        t0 = None if start is None else self.start_time + int(round(start * 1e9))
        t1 = None
        if duration is not None:
            t1 = (t0 if t0 is not None else self.start_time) + int(round(duration * 1e9))
        return t0, t1

    def messages(self, topics: Iterable[str] | str | Pattern | None = None, *,
                 start: float | None = None, duration: float | None = None,
                 start_time: int | None = None, end_time: int | None = None,
                 ) -> Iterator[BagMessage]:
        """Messages in log-time order (ties: file order).

        ``topics``: names, one name, a compiled regex (``re.search``), or None for all.
        ``start``/``duration``: seconds relative to the bag's first message; or absolute
        ``start_time`` (inclusive) / ``end_time`` (exclusive) in ns.
        Raises CorruptBagError when a damaged chunk is reached."""
        if start is not None or duration is not None:
            start_time, end_time = self.time_range(start, duration)
        wanted = self._select_channels(topics)
        if not wanted:
            return
        info = {}
        for cid in wanted:
            ch = self.channels[cid]
            schema = self.schemas.get(ch.schema_id)
            info[cid] = (ch.topic, schema.name if schema else "")
        chunks = [c for c in self._chunks
                  if (start_time is None or c.end >= start_time)
                  and (end_time is None or c.start < end_time)
                  and (not c.counts or any(cid in wanted for cid in c.counts))]
        chunks.sort(key=lambda c: (c.start, c.offset))
        heap: list = []
        seq = 0
        for lt, pt, cid, _s, data in self._loose:
            if cid in wanted and (start_time is None or lt >= start_time) \
                    and (end_time is None or lt < end_time):
                heappush(heap, (lt, seq, pt, cid, data))
                seq += 1
        i = 0
        while heap or i < len(chunks):
            while i < len(chunks) and (not heap or chunks[i].start <= heap[0][0]):
                for lt, pt, cid, data in self._chunk_messages_checked(chunks[i]):
                    if cid in wanted and (start_time is None or lt >= start_time) \
                            and (end_time is None or lt < end_time):
                        heappush(heap, (lt, seq, pt, cid, data))
                        seq += 1
                i += 1
            if heap:
                lt, _, pt, cid, data = heappop(heap)
                topic, type_name = info[cid]
                yield BagMessage(topic, type_name, lt, pt, data, cid)

    def _chunk_messages_checked(self, ref: _ChunkRef):
        if not self._skip_damaged:
            return self._chunk_messages(ref)
        try:
            return self._chunk_messages(ref)
        except (CorruptBagError, TruncatedBagError) as err:
            self.warnings.append(f"{err}; chunk skipped")
            return []

    def _chunk_messages(self, ref: _ChunkRef):
        body = self._read_at(ref.offset + 9, ref.length - 9)
        if len(body) != ref.length - 9:
            raise TruncatedBagError(f"{self.path} is truncated: chunk at byte {ref.offset} "
                                    "is incomplete")
        start, end, usize, ucrc, clen = struct.unpack_from("<QQQII", body, 0)
        compression = body[32:32 + clen].decode("utf-8", "replace")
        (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
        data = self._decompress(ref.offset, compression, body[40 + clen:40 + clen + dlen],
                                usize, ucrc)
        out = []
        pos, n = 0, len(data)
        unpack_rec, unpack_msg = _REC.unpack_from, _MSG.unpack_from
        while pos < n:
            op, length = unpack_rec(data, pos)
            if op == _OP_MESSAGE:
                cid, _seq, lt, pt = unpack_msg(data, pos + 9)
                out.append((lt, pt, cid, data[pos + 31:pos + 9 + length]))
            pos += 9 + length
        if pos != n:
            raise CorruptBagError(f"{self.path} is corrupted: bad record inside the chunk at "
                                  f"byte {ref.offset}")
        return out

    def decoded(self, topics=None, *, warn: Callable[[str], None] | None = None, **kw,
                ) -> Iterator[tuple[BagMessage, Any]]:
        """(BagMessage, deserialised message) pairs; topics whose type is not installed are
        skipped with one warning each; MissingTypesError if no selected topic is decodable."""
        from rclpy.serialization import deserialize_message

        from fcp_gait_ros.bag.schema import get_message_class
        warn = warn or _log.warning
        classes, selected = {}, self._select_channels(topics)
        for cid in selected:
            t = self.schemas.get(self.channels[cid].schema_id)
            try:
                classes[cid] = get_message_class(t.name if t else "")
            except UnknownTypeError as err:
                warn(f"skipping {self.channels[cid].topic}: {err}")
        if selected and not classes:
            raise MissingTypesError(f"{self.path}: none of the selected topics has an installed "
                                    "message type")
        names = [self.channels[cid].topic for cid in classes]
        for m in self.messages(names, **kw):
            yield m, deserialize_message(m.data, classes[m.channel_id])

    def close(self) -> None:
        self._f.close()

    def __enter__(self) -> "BagReader":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def open_bag(path: str | os.PathLike, **kw) -> BagReader:
    return BagReader(path, **kw)


def recover(src: str | os.PathLike, dst: str | os.PathLike, *, overwrite: bool = False,
            chunk_size: int | None = None) -> RecoverReport:
    """Rewrite a bag (typically one without summary: a killed recorder) as a complete,
    indexed file: every message of every complete, undamaged chunk, in log-time order, with
    the original schemas, channels (QoS and type-hash metadata), metadata records and
    attachments.  Damaged chunks are skipped with a warning.  ``dst`` must differ from
    ``src``."""
    from fcp_gait_ros.bag.writer import DEFAULT_CHUNK_SIZE, BagWriter
    from fcp_gait_ros.bag.writer import Attachment as _Att
    src, dst = Path(src), Path(dst)
    if dst.exists() and src.exists() and os.path.samefile(src, dst):
        raise BagError(f"recover: the output must be another file than {src}")
    reader = BagReader(src, allow_incomplete=True, skip_damaged_chunks=True)
    with reader:
        writer = BagWriter(dst, None, (), chunk_size=chunk_size or DEFAULT_CHUNK_SIZE,
                           flush_interval=None, overwrite=overwrite, metadata_name=None)
        try:
            for name, data in reader.metadata().items():
                writer._add_metadata_raw(name, data)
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
                    type_hash=ch.metadata.get("topic_type_hash", ""),
                    schema_text=schema.data.decode("utf-8", "replace"),
                    schema_encoding=schema.encoding, message_encoding=ch.message_encoding)
            count = 0
            for m in reader.messages([reader.channels[c].topic for c in ids]):
                writer.write(ids[m.channel_id], m.data, m.log_time, m.publish_time)
                count += 1
            writer.close()
        except BaseException:
            try:
                writer.close()
            except BagError:
                pass
            raise
        return RecoverReport(src, dst, count, writer.chunk_count, reader.complete,
                             list(reader.warnings))
