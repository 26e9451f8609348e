"""Recorder: an rclpy node that records topics of a running graph into a ros2 MCAP bag.

It works like ``ros2 bag record`` (rosbag2 Jazzy ``rosbag2_transport/recorder.cpp``):
discovery every ``discovery_period`` seconds; a raw subscription (the CDR bytes, nothing
deserialised) with rosbag2's adapted QoS (:func:`~fcp_gait_ros.bag.qos.adapt_request_to_offers`)
and a history of 100; the publishers' offered QoS and common type hash in the channel.
``log_time`` is the receive time on ONE clock: the latest ``/clock`` (``clock='sim'``;
earlier messages are held and written with the first one) or ``time.time_ns()``
(``clock='wall'``); ``publish_time`` is the header stamp read from the CDR bytes, else
log_time (docs/bags.md, "Clocks").  The callback only timestamps and queues; a writer
thread drains the queue into :class:`BagWriter`.  A write error is logged once and stops
the recording, not the graph (:attr:`Recorder.error`).  :meth:`close` (also called by
``destroy_node``) writes the :data:`RESULT_METADATA` record (the wall time between the
first and the last ``/clock``; with ``summary_file``, the simulator's run summary) and the
summary, leaving a complete, indexed file.
"""
from __future__ import annotations

import collections
import json
import os
import re
import struct
import threading
import time
from collections.abc import Iterable, Mapping
from re import Pattern
from typing import Any

from rclpy.node import Node
from rclpy.qos import HistoryPolicy

from fcp_gait_ros.bag.errors import BagError, BagWriteError, UnknownTypeError
from fcp_gait_ros.bag.qos import adapt_request_to_offers
from fcp_gait_ros.bag.runmeta import RESULT_METADATA
from fcp_gait_ros.bag.schema import get_message_class, has_header
from fcp_gait_ros.bag.writer import DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, Attachment, BagWriter

__all__ = ["Recorder", "topic_selector", "RESULT_METADATA"]

_STAMP = struct.Struct("<iI")
_MAX_PENDING = 200_000
_SUBSCRIPTION_DEPTH = 100


def topic_selector(topics: Iterable[str] | str | Pattern | None, exclude: str | Pattern | None, include_hidden: bool):
    """A predicate topic -> bool.  ``topics``: None (all), a list of names, or a regex
    (str or compiled; ``re.search`` on the full topic name)."""
    if isinstance(topics, str):
        topics = re.compile(topics)
    if isinstance(exclude, str):
        exclude = re.compile(exclude)
    names = None if topics is None or isinstance(topics, re.Pattern) else \
        {t if t.startswith("/") else "/" + t for t in topics}

    def select(topic: str) -> bool:
        if exclude is not None and exclude.search(topic):
            return False
        if names is not None:
            return topic in names
        if not include_hidden and any(part.startswith("_") for part in topic.split("/")):
            return False
        if topics is not None:
            return bool(topics.search(topic))
        return True
    return select


class Recorder(Node):
    """``Recorder('recorder', 'run.mcap', topics=None, clock='sim')`` records every topic.

    ``metadata``/``attachments`` go to :class:`BagWriter` (scenario, parameters...).
    Spin the node with any executor; call :meth:`close` (or ``destroy_node``) at the end.
    """

    def __init__(self, node_name: str = "fcp_bag_recorder", output: str = "run.mcap",
                 topics: Iterable[str] | str | Pattern | None = None, clock: str = "sim", *,
                 exclude: str | Pattern | None = None, include_hidden: bool = False,
                 metadata: Mapping[str, Any] | None = None, attachments: Iterable[Attachment | str] = (),
                 discovery_period: float = 0.5, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL, overwrite: bool = False, clock_topic: str = "/clock",
                 summary_file: str | None = None, **node_kwargs):
        if clock not in ("sim", "wall"):
            raise ValueError(f"clock must be 'sim' or 'wall', not {clock!r}")
        meta = {"clock": clock}
        meta.update(metadata or {})
        # open the file first: an unwritable output is an error before anything else runs
        self.writer = BagWriter(output, meta, attachments, chunk_size=chunk_size,
                                flush_interval=flush_interval, overwrite=overwrite)
        super().__init__(node_name, **node_kwargs)
        self.clock_mode = clock
        self.clock_topic = clock_topic
        self.error: BagWriteError | None = None
        self._select = topic_selector(topics, exclude, include_hidden)
        self._rec_subs: dict[str, Any] = {}
        self._warned: set[str] = set()
        self._counts: collections.Counter = collections.Counter()
        self._queue: collections.deque = collections.deque()
        self._sim_now: int | None = None
        self._recording = True
        self._closed = False
        self._started = time.monotonic()
        self._started_wall = time.time()
        self.summary_file = summary_file
        self._clock_count = 0
        self._clock_first: tuple[int, float] | None = None   # (sim ns, wall s) of the first /clock
        self._clock_last: tuple[int, float] | None = None
        self._clock_warned = False
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._writer_loop, name=f"{node_name}-writer", daemon=True)
        self._thread.start()
        self._timer = self.create_timer(discovery_period, self._discover)
        self._discover()

    # -- state ----------------------------------------------------------------------------
    @property
    def recording(self) -> bool:
        return self._recording and self.error is None

    @property
    def topics_recorded(self) -> dict[str, str]:
        return self.writer.topics

    @property
    def message_count(self) -> int:
        return self.writer.message_count

    # -- discovery ------------------------------------------------------------------------
    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def _discover(self) -> None:
        if not self.recording or self._closed:
            return
        if self.clock_mode == "sim" and self._sim_now is None and not self._clock_warned \
                and time.monotonic() - self._started > 5.0:
            self._clock_warned = True
            self.get_logger().warning(
                f"no {self.clock_topic} received after 5 s: messages are held until the first "
                "one (record with clock='wall' for a graph without a simulator)")
        try:
            names_and_types = self.get_topic_names_and_types()
        except Exception as err:  # context shutting down
            self._warn_once("discovery", f"topic discovery failed: {err}")
            return
        for topic, types in names_and_types:
            if topic in self._rec_subs:
                continue
            is_clock = topic == self.clock_topic and self.clock_mode == "sim"
            if not is_clock and not self._select(topic):
                continue
            if len(types) != 1:
                self._warn_once(topic, f"not recording {topic}: more than one type {types}")
                continue
            type_name = types[0]
            try:
                cls = get_message_class(type_name)
            except UnknownTypeError as err:
                self._warn_once(topic, f"not recording {topic}: {err}")
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue  # a subscriber-only topic: wait for its publisher
            self._subscribe(topic, type_name, cls, infos, record=self._select(topic))

    def _subscribe(self, topic: str, type_name: str, cls, infos, record: bool) -> None:
        offers = [i.qos_profile for i in infos]
        hashes = {str(i.topic_type_hash) for i in infos} - {"INVALID"}
        if len(hashes) > 1:
            self.get_logger().warning(f"type hashes of {topic} conflict: {sorted(hashes)}")
        type_hash = hashes.pop() if len(hashes) == 1 else None
        cid = None
        if record:
            try:
                cid = self.writer.add_topic(topic, type_name, qos_profiles=offers, type_hash=type_hash)
            except UnknownTypeError as err:
                self._warn_once(topic, f"not recording {topic}: {err}")
                return
            except BagWriteError as err:
                self._on_write_error(err)
                return
        qos = adapt_request_to_offers(topic, offers)
        qos.history, qos.depth = HistoryPolicy.KEEP_LAST, _SUBSCRIPTION_DEPTH
        callback = self._make_clock_callback(cid) if topic == self.clock_topic and self.clock_mode == "sim" \
            else self._make_callback(topic, cid, has_header(type_name))
        self._rec_subs[topic] = self.create_subscription(cls, topic, callback, qos, raw=True)
        if record:
            self.get_logger().info(f"recording {topic} [{type_name}]")

    # -- callbacks (hot path) -------------------------------------------------------------
    def _make_callback(self, topic: str, cid: int, header: bool):
        counts = self._counts
        unpack = _STAMP.unpack_from
        wall = self.clock_mode == "wall"

        def callback(data: bytes) -> None:
            if not self._recording:
                return
            counts[topic] += 1
            lt = time.time_ns() if wall else self._sim_now
            if header and len(data) >= 12:
                sec, nsec = unpack(data, 4)
                pt = sec * 1_000_000_000 + nsec
            else:
                pt = None
            if lt is None and len(self._queue) >= _MAX_PENDING:   # no /clock yet: held in the queue
                self._queue.popleft()
                self._warn_once("pending", f"no {self.clock_topic} yet: dropping the oldest held messages")
            self._queue.append((cid, lt, pt, data))
        return callback

    def _make_clock_callback(self, cid: int | None):
        unpack = _STAMP.unpack_from
        topic = self.clock_topic

        def callback(data: bytes) -> None:
            if len(data) < 12:
                return
            sec, nsec = unpack(data, 4)
            now = sec * 1_000_000_000 + nsec
            self._sim_now = now
            if not self._recording:
                return
            self._clock_last = (now, time.time())
            self._clock_first = self._clock_first or self._clock_last
            self._clock_count += 1
            if cid is not None:
                self._counts[topic] += 1
                self._queue.append((cid, now, now, data))
        return callback

    # -- writing --------------------------------------------------------------------------
    def _on_write_error(self, err: BagWriteError) -> None:
        if self.error is None:
            self.error = err
            self._recording = False
            self._queue.clear()
            try:
                self.get_logger().error(f"recording stopped: {err}")
            except Exception:
                pass

    def _drain(self) -> None:
        """Write the queue; a message held before the first /clock (log time None) gets its time."""
        q, write, first = self._queue, self.writer.write, self._clock_first
        try:
            while q and (first is not None or q[0][1] is not None):
                cid, lt, pt, data = q.popleft()
                lt = first[0] if lt is None else lt
                write(cid, data, lt, lt if pt is None else pt)
            self.writer.flush_if_due()
        except BagError as err:  # a write error, or the bag closed underneath us
            self._on_write_error(err if isinstance(err, BagWriteError) else BagWriteError(str(err)))

    def _writer_loop(self) -> None:
        while not self._wake.is_set():
            if self.error is None:
                self._drain()
            self._wake.wait(0.01)

    # -- closing --------------------------------------------------------------------------
    def close(self) -> None:
        """Stop recording and write the summary (complete, indexed file).  Idempotent."""
        if self._closed:
            return
        self._closed = True
        self._recording = False
        try:
            self._timer.cancel()
        except Exception:  # the context is shut down
            pass
        self._wake.set()
        self._thread.join(timeout=30)
        if self.error is None:
            if self.clock_mode == "sim" and self._clock_first is None and self._queue:
                self.get_logger().warning(
                    f"{len(self._queue)} messages arrived before any {self.clock_topic} and were not written")
            self._drain()
            self._write_result()
        try:
            self.writer.close()
        except BagWriteError as err:
            self._on_write_error(err)

    def _result(self) -> dict:
        out: dict = {"clock_messages": self._clock_count}
        if self._clock_first is not None:
            (s0, w0), (s1, w1) = self._clock_first, self._clock_last
            out.update(first_clock_ns=s0, last_clock_ns=s1, clock_wall_time_s=round(w1 - w0, 6))
        if self.summary_file:
            try:
                if os.stat(self.summary_file).st_mtime >= self._started_wall - 1.0:
                    with open(self.summary_file, encoding="utf-8") as f:
                        summary = json.load(f)
                    out["summary"] = json.dumps(summary, sort_keys=True)
                    for key in ("trajectory_sha256", "ticks", "wall_time_s", "rtf", "layout",
                                "deadline_misses", "interrupted"):
                        if key in summary:
                            out[key] = summary[key]
            except (OSError, ValueError) as err:
                self._warn_once("summary", f"no run summary in the bag: {self.summary_file}: {err}")
        return out

    def _write_result(self) -> None:
        try:
            self.writer.add_metadata(RESULT_METADATA, self._result())
        except BagWriteError as err:
            self._on_write_error(err)
        except Exception as err:  # never lose the bag over its epilogue
            self._warn_once("result", f"could not write the {RESULT_METADATA} record: {err}")

    def destroy_node(self):
        self.close()
        return super().destroy_node()
