"""BagWriter: a ros2-profile MCAP file as rosbag2 Jazzy's MCAP storage plugin writes it.

What is written (docs/bags.md explains each choice with the rosbag2 source it follows):

* header: profile ``ros2``, library ``fcp_gait_ros <version> (mcap-python <version>)``;
* one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, data = the
  full definition text (:mod:`fcp_gait_ros.bag.schema`);
* one channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (the
  publishers' QoS in rosbag2's YAML form, :mod:`fcp_gait_ros.bag.qos`) and
  ``topic_type_hash`` (RIHS01);
* messages: CDR bytes as they came off the wire (or ``rclpy.serialization``), ``log_time``
  given by the caller (one clock for the whole file), ``publish_time`` = the header stamp
  when the caller has one, else = log_time; ``sequence`` 0 (as rosbag2);
* zstd-compressed chunks of at most :data:`DEFAULT_CHUNK_SIZE` bytes of uncompressed
  records, each followed by its message indexes; a chunk is also closed when it is older
  than ``flush_interval`` seconds (wall time), so a ``kill -9`` of the writing process loses
  at most the chunk in progress: <= 1 MiB of records or <= 1 s of recording;
* a metadata record named ``fcp_gait_ros`` (never ``rosbag2``: rosbag2 parses a record of
  that name as its BagMetadata) with the scenario, the parameters, the project version and
  git revision, written right after the header so that it survives a killed recorder;
* optional attachments (the scenario YAML...), also written at open;
* on close: summary (schemas, channels, statistics, chunk/metadata/attachment indexes,
  summary offsets) and footer, with CRCs.

Why its own chunking instead of ``mcap.writer.Writer`` (whose record classes it uses for
every record but the messages): the recorder writes about 100 messages per control tick of a
20-leg run, and ``mcap``'s ``Writer.add_message`` builds each Message record field by
field and its MessageIndex entry object by object.  One ``struct.pack`` per message and
the index kept as a flat list cost 4.7 us per message against 19 us with ``mcap``'s writer,
measured beside a running graph; 1.3-3.6 us against 3.4-8.1 us in a bare loop (100 000
messages of 260 bytes, zstd, 1 MiB chunks, a shared two-core machine).  And ``mcap``'s
writer closes a chunk only when it is full; this one also closes it when it is
``flush_interval`` old, which is what bounds the loss of a ``kill -9`` below.

Every byte goes to the file through ``os.write`` (no user-space buffer): what the writer
has handed over is in the kernel, and an I/O error (ENOSPC, EFBIG, EIO) is raised at once
as :class:`~fcp_gait_ros.bag.errors.BagWriteError`.  After such an error the writer is
*failed*: every later ``write`` raises the same error, and ``close()`` releases the file
without writing more; the file is then readable by the recovery path up to its last
complete chunk (:func:`fcp_gait_ros.bag.reader.recover`).
"""
from __future__ import annotations

import errno
import json
import mimetypes
import os
import re
import struct
import subprocess
import threading
import time
import zlib
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from importlib import metadata as distributions
from pathlib import Path
from typing import Any

import lz4.frame
import mcap
import zstandard
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Attachment as _AttachmentRecord
from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from fcp_gait_ros.bag import schema as _schema
from fcp_gait_ros.bag.errors import BagOpenError, BagWriteError
from fcp_gait_ros.bag.qos import qos_profiles_to_yaml

__all__ = ["BagWriter", "DEFAULT_CHUNK_SIZE", "DEFAULT_FLUSH_INTERVAL", "METADATA_NAME",
           "project_version", "git_revision", "Attachment"]

#: uncompressed bytes of records per chunk (rosbag2's MCAP default is 768 KiB)
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: a chunk older than this many wall-clock seconds is closed at the next write/flush_if_due
DEFAULT_FLUSH_INTERVAL = 1.0
#: name of the project's metadata record
METADATA_NAME = "fcp_gait_ros"

_PROJECT_ROOT = Path(__file__).resolve().parents[2]


def project_version() -> str:
    """The installed distribution's version, else package.xml's <version>, else 0+unknown."""
    for name in ("fcp_gait_ros", "fcp-gait-ros"):
        try:
            return distributions.version(name)
        except distributions.PackageNotFoundError:
            pass
    try:
        text = (_PROJECT_ROOT / "package.xml").read_text(encoding="utf-8")
        m = re.search(r"<version>\s*([^<\s]+)\s*</version>", text)
        if m:
            return m.group(1)
    except OSError:
        pass
    return "0+unknown"


def git_revision() -> str:
    """``<sha>`` (``<sha>+dirty`` with uncommitted changes) of the source tree, else
    $FCP_GIT_REVISION, else 'unknown'."""
    env = os.environ.get("FCP_GIT_REVISION")
    if env:
        return env
    try:
        sha = subprocess.run(["git", "-C", str(_PROJECT_ROOT), "rev-parse", "HEAD"],
                             capture_output=True, text=True, timeout=5)
        if sha.returncode != 0:
            return "unknown"
        dirty = subprocess.run(
            ["git", "-C", str(_PROJECT_ROOT), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True, text=True, timeout=5)
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


class Attachment:
    """An attachment to write at open: ``Attachment(name, data, media_type)`` or
    ``Attachment.from_file(path)``."""

    __slots__ = ("name", "data", "media_type", "create_time")

    def __init__(self, name: str, data: bytes | str, media_type: str = "application/octet-stream",
                 create_time: int = 0):
        self.name = name
        self.data = data.encode("utf-8") if isinstance(data, str) else bytes(data)
        self.media_type = media_type
        self.create_time = int(create_time)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Attachment:
        p = Path(path)
        try:
            data = p.read_bytes()
            mtime = p.stat().st_mtime_ns
        except OSError as err:
            raise BagOpenError(f"cannot read attachment {p}: {err.strerror}") from None
        if p.suffix in (".yaml", ".yml"):
            media = "application/yaml"
        else:
            media = mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        return cls(p.name, data, media, mtime)


class _FileStream:
    """Unbuffered file for mcap.Writer: os.write, errors as BagWriteError."""

    def __init__(self, fd: int, path: Path):
        self._fd = fd
        self._path = path
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        total = len(view)
        while view:
            try:
                n = os.write(self._fd, view)
            except InterruptedError:
                continue
            except OSError as err:
                name = errno.errorcode.get(err.errno, str(err.errno))
                raise BagWriteError(f"writing {self._path} failed after {self._pos} bytes: "
                                    f"{err.strerror} ({name})") from None
            self._pos += n
            view = view[n:]
        return total

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def fsync(self) -> None:
        try:
            os.fsync(self._fd)
        except OSError as err:
            raise BagWriteError(f"fsync of {self._path} failed: {err.strerror}") from None

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            try:
                os.close(fd)
            except OSError as err:
                raise BagWriteError(f"closing {self._path} failed: {err.strerror}") from None


MAGIC = b"\x89MCAP0\r\n"
_RECORD = struct.Struct("<BQ")              # every record: opcode, length of the body
_MSG_HEAD = struct.Struct("<BQHIQQ")        # + Message body: channel, sequence, log, publish time
_MSG_FIELDS = _MSG_HEAD.size - _RECORD.size  # Message body bytes before the data
_CHUNK_FIELDS = struct.Struct("<QQQII")     # Chunk: start, end, uncompressed size and CRC, len(compression)
_MESSAGE_INDEX_HEAD = struct.Struct("<BQHI")  # opcode, length, channel, length of the (time, offset) array
_FOOTER_FIELDS = struct.Struct("<QQI")      # Footer: summary start, summary offset start, summary CRC
#: chunk compression -> a function compressing the records of a chunk (None: stored as they are)
_COMPRESSORS = {"zstd": lambda: zstandard.ZstdCompressor(level=3).compress,
                "lz4": lambda: lz4.frame.compress, "": lambda: None}


def _encoded(record) -> bytes:
    """One record, encoded by mcap's record classes."""
    b = RecordBuilder()
    record.write(b)
    return b.end()


def _metadata_strings(meta: Mapping[str, Any]) -> dict[str, str]:
    out: dict[str, str] = {}
    for key, value in meta.items():
        if value is None:
            continue
        if isinstance(value, str):
            out[str(key)] = value
        elif isinstance(value, (bytes, bytearray)):
            out[str(key)] = bytes(value).decode("utf-8", "replace")
        else:
            out[str(key)] = json.dumps(value, sort_keys=True, default=str)
    return out


class BagWriter:
    """Write a ros2 MCAP bag.

    ``BagWriter(path, metadata={'scenario': 'straight', 'parameters': {...}},
    attachments=[Attachment.from_file('config/scenarios/straight.yaml')])``

    ``metadata`` values that are not strings are stored as JSON; ``project_version``,
    ``git_revision``, ``created`` (ISO 8601 UTC), ``ros_distro`` and ``writer`` are added
    unless given.  Raises :class:`BagOpenError` when the file cannot be created and
    :class:`BagWriteError` when a write fails.  Not thread-safe by itself beyond an
    internal lock around each call (one writer thread is the intended use).

    The records (MCAP spec v0): Schema, Channel, Metadata and Attachment records go
    straight into the data section (so they survive an interrupted recording); Message
    records are collected into the current chunk with one ``struct.pack`` each; a full (or
    old) chunk is compressed and written, followed by its MessageIndex records, in a single
    ``write``.  ``close`` writes DataEnd, the summary (schemas, channels, statistics,
    chunk/attachment/metadata indexes, summary offsets) and the footer with the summary
    CRC.  Every record but the messages is encoded by the ``mcap`` library's record classes.
    """

    def __init__(self, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None,
                 attachments: Iterable[Attachment | str | os.PathLike] = (), *,
                 chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval: float | None = DEFAULT_FLUSH_INTERVAL,
                 compression: str = "zstd", overwrite: bool = False,
                 metadata_name: str | None = METADATA_NAME):
        if metadata_name == "rosbag2":
            raise ValueError("a metadata record named 'rosbag2' must be a rosbag2 BagMetadata")
        self.compression = "" if compression == "none" else compression
        if self.compression not in _COMPRESSORS:
            raise ValueError(f"unknown compression {compression!r}")
        self._compress = _COMPRESSORS[self.compression]()
        self.path = Path(path)
        self._lock = threading.Lock()
        self._error: BagWriteError | None = None
        self._closed = False
        self._channels: dict[str, int] = {}
        self._channel_types: dict[str, str] = {}
        self._schemas: dict[str, int] = {}
        self._records: dict[type, list] = {Schema: [], Channel: [], ChunkIndex: [],
                                           AttachmentIndex: [], MetadataIndex: []}
        self._counts: dict[int, int] = {}        # channel id -> messages written
        self._flush_interval = flush_interval
        self._chunk_started: float | None = None
        self._chunk_size = int(chunk_size)
        self._new_chunk()
        atts = [a if isinstance(a, Attachment) else Attachment.from_file(a) for a in attachments]

        flags = os.O_WRONLY | os.O_CREAT | getattr(os, "O_CLOEXEC", 0)
        flags |= os.O_TRUNC if overwrite else os.O_EXCL
        if self.path.is_dir():
            raise BagOpenError(f"cannot create bag {self.path}: it is a directory")
        try:
            parent = self.path.parent
            if not parent.exists():
                parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise BagOpenError(f"cannot create bag {self.path}: file exists "
                               "(choose another name or overwrite)") from None
        except OSError as err:
            raise BagOpenError(f"cannot create bag {self.path}: {err.strerror}") from None
        self._stream = _FileStream(fd, self.path)
        try:
            version = project_version()
            self.metadata = {
                "project": "fcp_gait_ros",
                "project_version": version,
                "git_revision": git_revision(),
                "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
                "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
                "writer": "fcp_gait_ros.bag.writer.BagWriter",
            }
            self.metadata.update(_metadata_strings(metadata or {}))
            self._stream.write(MAGIC)
            self._write_record(Header(profile="ros2", library=f"fcp_gait_ros {version} "
                                      f"(mcap-python {getattr(mcap, '__version__', '?')})"))
            if metadata_name is not None:
                self._write_metadata(metadata_name, self.metadata)
            now = time.time_ns()
            for a in atts:
                self._write_attachment(a, now)
        except BagWriteError as err:
            self._stream.close()
            raise BagOpenError(f"cannot write bag {self.path}: {err}") from None

    # -- properties ---------------------------------------------------------------------
    @property
    def failed(self) -> BagWriteError | None:
        """The write error that stopped this writer, or None."""
        return self._error

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    @property
    def topics(self) -> dict[str, str]:
        """topic -> type of every channel added."""
        return dict(self._channel_types)

    @property
    def chunk_count(self) -> int:
        return len(self._records[ChunkIndex])

    def channel_id(self, topic: str) -> int | None:
        return self._channels.get(topic)

    # -- records ------------------------------------------------------------------------
    def _write_record(self, record) -> tuple[int, int]:
        """Write one record (encoded by mcap); its (offset, length)."""
        b = RecordBuilder()
        record.write(b)
        data, offset = b.end(), self._stream.tell()
        self._stream.write(data)
        return offset, len(data)

    def _write_metadata(self, name: str, data: dict[str, str]) -> None:
        offset, length = self._write_record(Metadata(name=name, metadata=data))
        self._records[MetadataIndex].append(MetadataIndex(offset=offset, length=length, name=name))

    def _write_attachment(self, a: Attachment, log_time: int) -> None:
        offset, length = self._write_record(_AttachmentRecord(
            create_time=a.create_time, log_time=log_time, name=a.name, media_type=a.media_type,
            data=a.data))
        self._records[AttachmentIndex].append(AttachmentIndex(
            offset=offset, length=length, create_time=a.create_time, log_time=log_time,
            data_size=len(a.data), name=a.name, media_type=a.media_type))

    def _new_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._size = 0
        self._index: dict[int, list[int]] = {}   # channel id -> [log time, offset, ...]
        self._cstart = self._cend = 0
        self._chunk_started = None

    def _close_chunk(self) -> None:
        """Compress and write the chunk in progress and its message indexes, if any."""
        if not self._index:
            return
        records = b"".join(self._parts)
        compressed = self._compress(records) if self._compress else records
        comp = self.compression.encode()
        body = _CHUNK_FIELDS.pack(self._cstart, self._cend, len(records),
                                  zlib.crc32(records), len(comp)) + comp + \
            struct.pack("<Q", len(compressed))
        chunk_head = _RECORD.pack(Opcode.CHUNK, len(body) + len(compressed))
        chunk_start = self._stream.tell()
        chunk_length = _RECORD.size + len(body) + len(compressed)
        index_offsets: dict[int, int] = {}
        index_parts: list[bytes] = []
        pos = chunk_start + chunk_length
        for cid in sorted(self._index):
            entries = self._index[cid]
            n = len(entries) // 2
            rec = _MESSAGE_INDEX_HEAD.pack(Opcode.MESSAGE_INDEX,
                                           _MESSAGE_INDEX_HEAD.size - _RECORD.size + 16 * n, cid,
                                           16 * n) + struct.pack(f"<{2 * n}Q", *entries)
            index_offsets[cid] = pos
            pos += len(rec)
            index_parts.append(rec)
        index_bytes = b"".join(index_parts)
        chunk_index = ChunkIndex(
            message_start_time=self._cstart, message_end_time=self._cend,
            chunk_start_offset=chunk_start, chunk_length=chunk_length,
            message_index_offsets=index_offsets, message_index_length=len(index_bytes),
            compression=self.compression, compressed_size=len(compressed),
            uncompressed_size=len(records))
        self._new_chunk()
        self._stream.write(b"".join((chunk_head, body, compressed, index_bytes)))
        self._records[ChunkIndex].append(chunk_index)

    def _finish(self) -> None:
        self._close_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._stream.tell()
        chunks = self._records[ChunkIndex]
        statistics = Statistics(
            message_count=self.message_count, schema_count=len(self._records[Schema]),
            channel_count=len(self._records[Channel]),
            attachment_count=len(self._records[AttachmentIndex]),
            metadata_count=len(self._records[MetadataIndex]), chunk_count=len(chunks),
            message_start_time=min((c.message_start_time for c in chunks), default=0),
            message_end_time=max((c.message_end_time for c in chunks), default=0),
            channel_message_counts=dict(self._counts))
        summary = bytearray()
        offsets = []
        for opcode, group in ((Opcode.SCHEMA, self._records[Schema]),
                              (Opcode.CHANNEL, self._records[Channel]),
                              (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, chunks),
                              (Opcode.ATTACHMENT_INDEX, self._records[AttachmentIndex]),
                              (Opcode.METADATA_INDEX, self._records[MetadataIndex])):
            data = b"".join(_encoded(x) for x in group)
            if data:
                offsets.append(SummaryOffset(group_opcode=opcode,
                                             group_start=summary_start + len(summary),
                                             group_length=len(data)))
                summary += data
        summary_offset_start = summary_start + len(summary)
        for o in offsets:
            summary += _encoded(o)
        # the summary CRC covers the footer up to its CRC field
        crc = zlib.crc32(_RECORD.pack(Opcode.FOOTER, _FOOTER_FIELDS.size) +
                         struct.pack("<QQ", summary_start, summary_offset_start), zlib.crc32(summary))
        footer = _encoded(Footer(summary_start=summary_start,
                                 summary_offset_start=summary_offset_start, summary_crc=crc))
        self._stream.write(bytes(summary) + footer + MAGIC)

    # -- writing ------------------------------------------------------------------------
    def _check(self) -> None:
        if self._error is not None:
            raise self._error
        if self._closed:
            raise BagWriteError(f"bag {self.path} is closed")

    @contextmanager
    def _guard(self):
        """Hold the lock; a closed or failed writer raises, a write error fails the writer."""
        with self._lock:
            self._check()
            try:
                yield
            except BagWriteError as err:
                self._error = err
                raise

    def add_topic(self, topic: str, type_name: str, *, qos_profiles: Any = None,
                  type_hash: str | None = None, schema_text: str | None = None,
                  schema_encoding: str = "ros2msg", message_encoding: str = "cdr") -> int:
        """Register a topic (channel) and its type's schema; returns the channel id.

        ``qos_profiles``: a list of rclpy QoSProfiles / dicts (the publishers' offered
        QoS), or an already serialized YAML string; None -> ``[]``.  ``type_hash``: None ->
        looked up from the installed type description.  ``schema_text``: None -> generated
        from the installed .msg files (raises UnknownTypeError if the type is unknown).
        Registering a topic again returns its existing channel id."""
        with self._guard():
            if topic in self._channels:
                return self._channels[topic]
            type_name = _schema.canonical_type_name(type_name)
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                if schema_text is None:
                    schema_encoding, schema_text = _schema.full_text(type_name)
                schema_id = len(self._records[Schema]) + 1
                schema = Schema(id=schema_id, name=type_name, encoding=schema_encoding,
                                data=schema_text.encode("utf-8"))
                self._write_record(schema)
                self._records[Schema].append(schema)
                self._schemas[type_name] = schema_id
            if isinstance(qos_profiles, str):
                qos_yaml = qos_profiles
            else:
                qos_yaml = qos_profiles_to_yaml(qos_profiles or [])
            if type_hash is None:
                type_hash = _schema.topic_type_hash(type_name)
            cid = len(self._records[Channel]) + 1
            channel = Channel(id=cid, topic=topic, message_encoding=message_encoding,
                              schema_id=schema_id, metadata={"offered_qos_profiles": qos_yaml,
                                                             "topic_type_hash": type_hash})
            self._write_record(channel)
            self._records[Channel].append(channel)
            self._counts[cid] = 0
            self._channels[topic] = cid
            self._channel_types[topic] = type_name
            return cid

    def write(self, channel: int | str, data: bytes, log_time: int,
              publish_time: int | None = None) -> None:
        """Append one message (CDR bytes).  ``channel``: id from add_topic, or topic name."""
        cid = self._channels.get(channel) if type(channel) is str else channel
        with self._lock:
            if self._error is not None or self._closed:
                self._check()
            if cid not in self._counts:
                raise KeyError(f"topic {channel} was not added to {self.path}" if cid is None
                               else f"channel {cid} was not added to {self.path}")
            offset = self._size
            self._parts.append(_MSG_HEAD.pack(Opcode.MESSAGE, _MSG_FIELDS + len(data), cid, 0,
                                              log_time, log_time if publish_time is None
                                              else publish_time))
            self._parts.append(data)
            self._size = offset + _MSG_HEAD.size + len(data)
            idx = self._index.get(cid)
            if idx is None:
                if not self._index:
                    self._cstart = self._cend = log_time
                self._index[cid] = [log_time, offset]
            else:
                idx.append(log_time)
                idx.append(offset)
            if log_time < self._cstart:
                self._cstart = log_time
            elif log_time > self._cend:
                self._cend = log_time
            self._counts[cid] += 1
            try:
                if self._size >= self._chunk_size:
                    self._close_chunk()
                elif self._flush_interval is not None:
                    now = time.monotonic()
                    if self._chunk_started is None:
                        self._chunk_started = now
                    elif now - self._chunk_started > self._flush_interval:
                        self._close_chunk()
            except BagWriteError as err:
                self._error = err
                raise

    def write_message(self, topic: str, msg: Any, log_time: int,
                      publish_time: int | None = None) -> None:
        """Serialize an rclpy message (``rclpy.serialization.serialize_message``) and write
        it; the topic is added (without QoS information) on first use."""
        from rclpy.serialization import serialize_message  # rclpy only for this method
        if topic not in self._channels:
            t = type(msg)
            pkg = t.__module__.split(".")[0]
            self.add_topic(topic, f"{pkg}/msg/{t.__name__}")
        self.write(topic, serialize_message(msg), log_time, publish_time)

    def flush(self, fsync: bool = False) -> None:
        """Close the chunk in progress (if it has messages) and hand it to the kernel."""
        with self._guard():
            self._close_chunk()
            self._chunk_started = None
            if fsync:
                self._stream.fsync()

    def flush_if_due(self) -> bool:
        """flush() if the chunk in progress is older than flush_interval; True if flushed."""
        if self._flush_interval is None or self._chunk_started is None:
            return False
        if time.monotonic() - self._chunk_started <= self._flush_interval:
            return False
        self.flush()
        return True

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        if name == "rosbag2":
            raise ValueError("a metadata record named 'rosbag2' must be a rosbag2 BagMetadata")
        with self._guard():
            self._write_metadata(name, _metadata_strings(data))

    def _add_metadata_raw(self, name: str, data: Mapping[str, str]) -> None:
        # recover(): copies records verbatim, a rosbag2 BagMetadata included
        with self._guard():
            self._write_metadata(name, dict(data))

    def add_attachment(self, attachment: Attachment, log_time: int | None = None) -> None:
        with self._guard():
            self._write_attachment(attachment, time.time_ns() if log_time is None else log_time)

    def close(self) -> None:
        """Write the summary and footer and close the file.  Idempotent.  If the writer
        failed before, only the file descriptor is released (and nothing raised)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._error is None:
                    self._finish()
                    self._stream.close()
            except BagWriteError as err:
                self._error = err
                raise
            finally:
                try:
                    self._stream.close()        # (again: a no-op after a close)
                except BagWriteError:
                    pass

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):
        try:
            if not self._closed:
                self._stream.close()
        except Exception:
            pass
