"""BagWriter: a ros2-profile MCAP file as rosbag2 Jazzy writes it (docs/bags.md), through
``mcap.writer.Writer``, with our chunk policy and file.

A chunk is closed when it holds ``chunk_size`` bytes of records (mcap) or is ``flush_interval``
seconds old (``Writer.flush``), so a ``kill -9`` loses at most the chunk in progress (<= 1 MiB,
<= 1 s); the metadata record and the attachments are written at open.  Every byte goes to
the file through ``os.write``; an I/O error (ENOSPC, EFBIG, EIO) raises
:class:`~fcp_gait_ros.bag.errors.BagWriteError` at once and fails the writer (later writes
raise it again, ``close()`` only releases the file; the recovery scan reads what was written).

Cost, measured (``BagWriter.write`` of 100 000 messages of 260 bytes on 100 channels, zstd,
1 MiB chunks, close included; a shared two-core machine at load average 4): 6.4-6.9 us per
message, against 2.0-2.3 us for the hand-packed chunk writer this replaced (``mcap``'s
``add_message`` builds a Message record and its index entry object by object).  That is
about 5 % of the 85 us of CPU the recorder spends per message in DDS and rclpy (docs/bags.md,
"Cost"), 0.45 ms per tick of 98 messages: taken, for one writer instead of two.
"""
from __future__ import annotations

import errno
import json
import mimetypes
import os
import subprocess
import threading
import time
from collections.abc import Iterable, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from importlib import metadata as distributions
from pathlib import Path
from typing import Any

from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

from fcp_gait_ros.bag import schema as _schema
from fcp_gait_ros.bag.errors import BagOpenError, BagWriteError
from fcp_gait_ros.bag.qos import qos_profiles_to_yaml

__all__ = ["BagWriter", "DEFAULT_CHUNK_SIZE", "DEFAULT_FLUSH_INTERVAL", "METADATA_NAME", "git_revision", "Attachment"]

#: uncompressed bytes of records per chunk (rosbag2's MCAP default is 768 KiB)
DEFAULT_CHUNK_SIZE = 1024 * 1024
#: a chunk older than this many wall-clock seconds is closed at the next write/flush_if_due
DEFAULT_FLUSH_INTERVAL = 1.0
#: name of the project's metadata record (never ``rosbag2``: rosbag2 parses that one)
METADATA_NAME = "fcp_gait_ros"

_PROJECT_ROOT = Path(__file__).resolve().parents[2]
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE,
                "none": CompressionType.NONE}


def git_revision() -> str:
    """``<sha>`` (``<sha>+dirty`` with uncommitted changes) of the source tree, else
    $FCP_GIT_REVISION, else 'unknown'."""
    if os.environ.get("FCP_GIT_REVISION"):
        return os.environ["FCP_GIT_REVISION"]
    git = ["git", "-C", str(_PROJECT_ROOT)]
    try:
        sha = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run([*git, "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    if sha.returncode != 0:
        return "unknown"
    return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")


@dataclass
class Attachment:
    """An attachment to write at open: ``Attachment(name, data, media_type)`` or
    ``Attachment.from_file(path)``."""
    name: str
    data: bytes | str
    media_type: str = "application/octet-stream"
    create_time: int = 0

    def __post_init__(self):
        self.data = self.data.encode("utf-8") if isinstance(self.data, str) else bytes(self.data)

    @classmethod
    def from_file(cls, path: str | os.PathLike) -> Attachment:
        p = Path(path)
        try:
            data, mtime = p.read_bytes(), p.stat().st_mtime_ns
        except OSError as err:
            raise BagOpenError(f"cannot read attachment {p}: {err.strerror}") from None
        media = "application/yaml" if p.suffix in (".yaml", ".yml") else \
            mimetypes.guess_type(p.name)[0] or "application/octet-stream"
        return cls(p.name, data, media, mtime)


class _FileStream:
    """The output of mcap's Writer: unbuffered ``os.write``, errors as BagWriteError."""

    def __init__(self, fd: int, path: Path):
        self._fd, self._path, self.pos = fd, path, 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self._fd, view)
            except InterruptedError:
                continue
            except OSError as err:
                name = errno.errorcode.get(err.errno, str(err.errno))
                raise BagWriteError(f"writing {self._path} failed after {self.pos} bytes: "
                                    f"{err.strerror} ({name})") from None
            self.pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self.pos

    def flush(self) -> None:
        pass

    def close(self) -> None:
        if self._fd >= 0:
            fd, self._fd = self._fd, -1
            try:
                os.close(fd)
            except OSError as err:
                raise BagWriteError(f"closing {self._path} failed: {err.strerror}") from None


def _metadata_strings(meta: Mapping[str, Any]) -> dict[str, str]:
    """Metadata values as strings: str as is, bytes decoded, anything else as JSON."""
    return {str(k): v if isinstance(v, str) else
            bytes(v).decode("utf-8", "replace") if isinstance(v, (bytes, bytearray)) else
            json.dumps(v, sort_keys=True, default=str) for k, v in meta.items() if v is not None}


class BagWriter:
    """Write a ros2 MCAP bag: ``BagWriter(path, metadata={'scenario': 'straight', ...},
    attachments=[Attachment.from_file('config/scenarios/straight.yaml')])``.

    ``metadata`` values that are not strings are stored as JSON; ``project_version``,
    ``git_revision``, ``created`` (ISO 8601 UTC), ``ros_distro`` and ``writer`` are added
    unless given.  :class:`BagOpenError` when the file cannot be created,
    :class:`BagWriteError` when a write fails.  Each call holds a lock.  A context manager.
    """

    def __init__(self, path: str | os.PathLike, metadata: Mapping[str, Any] | None = None,
                 attachments: Iterable[Attachment | str | os.PathLike] = (), *, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval: float | None = DEFAULT_FLUSH_INTERVAL,
                 compression: str = "zstd", overwrite: bool = False, metadata_name: str | None = METADATA_NAME):
        if compression not in _COMPRESSION:
            raise ValueError(f"unknown compression {compression!r}")
        self.path = Path(path)
        self._lock = threading.Lock()
        self._error: BagWriteError | None = None
        self._closed = False
        self._channels: dict[str, int] = {}
        self._channel_types: dict[str, str] = {}
        self._schemas: dict[str, int] = {}
        self._counts: dict[int, int] = {}        # channel id -> messages written
        self._flush_interval = flush_interval
        self._chunk_started: float | None = None  # monotonic time of the chunk's first message
        atts = [a if isinstance(a, Attachment) else Attachment.from_file(a) for a in attachments]
        if self.path.is_dir():
            raise BagOpenError(f"cannot create bag {self.path}: it is a directory")
        flags = os.O_WRONLY | os.O_CREAT | os.O_CLOEXEC | (os.O_TRUNC if overwrite else os.O_EXCL)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.path, flags, 0o644)
        except FileExistsError:
            raise BagOpenError(f"cannot create bag {self.path}: file exists "
                               "(choose another name or overwrite)") from None
        except OSError as err:
            raise BagOpenError(f"cannot create bag {self.path}: {err.strerror}") from None
        self._stream = _FileStream(fd, self.path)
        self._mcap = Writer(self._stream, chunk_size=int(chunk_size), compression=_COMPRESSION[compression])
        try:
            version = distributions.version("fcp_gait_ros")
        except distributions.PackageNotFoundError:
            version = "0+unknown"
        self.metadata = {
            "project": "fcp_gait_ros", "project_version": version, "git_revision": git_revision(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "ros_distro": os.environ.get("ROS_DISTRO", "jazzy"),
            "writer": "fcp_gait_ros.bag.writer.BagWriter", **_metadata_strings(metadata or {})}
        try:
            self._mcap.start("ros2", f"fcp_gait_ros {version} ({LIBRARY_IDENTIFIER})")
            if metadata_name is not None:
                self._mcap.add_metadata(metadata_name, self.metadata)
            for a in atts:
                self._mcap.add_attachment(a.create_time, time.time_ns(), a.name, a.media_type, a.data)
        except BagWriteError as err:
            self._stream.close()
            raise BagOpenError(f"cannot write bag {self.path}: {err}") from None
        self._pos = self._stream.pos              # where the last chunk ended

    @property
    def failed(self) -> BagWriteError | None:
        """The write error that stopped this writer, or None."""
        return self._error

    @property
    def message_count(self) -> int:
        return sum(self._counts.values())

    @property
    def topics(self) -> dict[str, str]:
        """topic -> type of every channel added."""
        return dict(self._channel_types)

    def channel_id(self, topic: str) -> int | None:
        return self._channels.get(topic)

    @contextmanager
    def _guard(self):
        """Hold the lock; a closed or failed writer raises, a write error fails the writer."""
        with self._lock:
            if self._error is not None:
                raise self._error
            if self._closed:
                raise BagWriteError(f"bag {self.path} is closed")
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
            if type_name not in self._schemas:
                if schema_text is None:
                    schema_encoding, schema_text = _schema.full_text(type_name)
                self._schemas[type_name] = self._mcap.register_schema(
                    type_name, schema_encoding, schema_text.encode("utf-8"))
            qos = qos_profiles if isinstance(qos_profiles, str) else qos_profiles_to_yaml(qos_profiles or [])
            type_hash = _schema.topic_type_hash(type_name) if type_hash is None else type_hash
            cid = self._mcap.register_channel(topic, message_encoding, self._schemas[type_name],
                                              {"offered_qos_profiles": qos, "topic_type_hash": type_hash})
            self._counts[cid] = 0
            self._channels[topic] = cid
            self._channel_types[topic] = type_name
            return cid

    def write(self, channel: int | str, data: bytes, log_time: int, publish_time: int | None = None) -> None:
        """Append one message (CDR bytes).  ``channel``: id from add_topic, or topic name."""
        cid = self._channels.get(channel) if type(channel) is str else channel
        with self._lock:                          # (not _guard: a generator costs 1 us here)
            if self._error is not None or self._closed:
                raise self._error or BagWriteError(f"bag {self.path} is closed")
            if cid not in self._counts:
                raise KeyError(f"topic {channel} was not added to {self.path}" if cid is None
                               else f"channel {cid} was not added to {self.path}")
            try:
                self._mcap.add_message(cid, log_time, data, log_time if publish_time is None else publish_time)
                self._counts[cid] += 1
                if self._stream.pos != self._pos:  # mcap closed the full chunk (this message in it)
                    self._pos, self._chunk_started = self._stream.pos, None
                elif self._flush_interval is not None:
                    now = time.monotonic()
                    if self._chunk_started is None:
                        self._chunk_started = now
                    elif now - self._chunk_started > self._flush_interval:
                        self._flush()
            except BagWriteError as err:
                self._error = err
                raise

    def write_message(self, topic: str, msg: Any, log_time: int, publish_time: int | None = None) -> None:
        """Serialize an rclpy message (``rclpy.serialization.serialize_message``) and write
        it; the topic is added (without QoS information) on first use."""
        from rclpy.serialization import serialize_message  # rclpy only for this method
        if topic not in self._channels:
            t = type(msg)
            self.add_topic(topic, f"{t.__module__.split('.')[0]}/msg/{t.__name__}")
        self.write(topic, serialize_message(msg), log_time, publish_time)

    def _flush(self) -> None:
        self._mcap.flush()
        self._pos, self._chunk_started = self._stream.pos, None

    def flush(self) -> None:
        """Close the chunk in progress (if it has messages) and hand it to the kernel."""
        with self._guard():
            self._flush()

    def flush_if_due(self) -> bool:
        """flush() if the chunk in progress is older than flush_interval; True if flushed."""
        if self._flush_interval is None or self._chunk_started is None or \
                time.monotonic() - self._chunk_started <= self._flush_interval:
            return False
        self.flush()
        return True

    def add_metadata(self, name: str, data: Mapping[str, Any], *, verbatim: bool = False) -> None:
        """A metadata record (values as in the constructor).  ``verbatim`` (recover): string
        values as they are, a record named ``rosbag2`` allowed."""
        if name == "rosbag2" and not verbatim:
            raise ValueError("a metadata record named 'rosbag2' must be a rosbag2 BagMetadata")
        with self._guard():
            self._mcap.add_metadata(name, dict(data) if verbatim else _metadata_strings(data))
            self._pos = self._stream.pos

    def add_attachment(self, attachment: Attachment, log_time: int | None = None) -> None:
        with self._guard():
            a = attachment
            self._mcap.add_attachment(a.create_time, time.time_ns() if log_time is None
                                      else log_time, a.name, a.media_type, a.data)
            self._pos = self._stream.pos

    def close(self) -> None:
        """Write the summary and footer and close the file.  Idempotent.  If the writer
        failed before, only the file descriptor is released (and nothing raised)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                if self._error is None:
                    self._mcap.finish()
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
