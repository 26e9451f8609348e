"""Player: republish a bag's messages with their recorded timing (like ``ros2 bag play``).

Messages go out in log-time order at their original spacing divided by ``rate`` (``start``
and ``duration``, seconds from the first message, select a window; ``loop`` repeats it),
as the CDR bytes they are stored as, each publisher with the recorded QoS
(:func:`~fcp_gait_ros.bag.qos.adapt_offer_to_recorded_offers`).  With ``clock=True`` a
recorded ``/clock`` is replayed whatever the selection, else one is synthesised from the log
time (at most one per ``clock_period``).  Topics whose type is not installed are skipped with
a warning (:class:`MissingTypesError` if none is left); ``progress`` receives
:class:`PlayProgress` about twice a second.
"""
from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from re import Pattern

from rclpy.duration import Duration
from rclpy.qos import QoSProfile
from rosgraph_msgs.msg import Clock

from fcp_gait_ros.bag.errors import MissingTypesError, UnknownTypeError
from fcp_gait_ros.bag.qos import adapt_offer_to_recorded_offers, qos_profiles_from_yaml
from fcp_gait_ros.bag.reader import BagReader
from fcp_gait_ros.bag.schema import get_message_class
from fcp_gait_ros.ros.cdr import encode_clock

__all__ = ["Player", "PlayProgress", "PlayResult"]

_log = logging.getLogger("fcp_gait_ros.bag.player")
_CLOCK_TYPE = "rosgraph_msgs/msg/Clock"


@dataclass
class PlayProgress:
    bag_time: float       # seconds since the start of the played window
    total: float          # length of the window [s]
    messages: int         # published so far (this pass)
    loop: int             # pass number, 0-based


@dataclass
class PlayResult:
    messages: int
    loops: int
    wall_time: float
    skipped_topics: list[str]
    stopped: bool


class Player:
    """``Player(node, 'run.mcap', rate=1.0).play()`` — blocking; :meth:`stop` from another
    thread (or a signal handler) ends it early."""

    def __init__(self, node, bag: str | BagReader, *, rate: float = 1.0,
                 start: float | None = None, duration: float | None = None,
                 topics: Iterable[str] | str | Pattern | None = None, loop: bool = False,
                 clock: bool = True, clock_topic: str = "/clock", clock_period: float = 0.001,
                 wait_for_subscribers: float = 0.0, progress: Callable[[PlayProgress], None] | None = None,
                 warn: Callable[[str], None] | None = None):
        if rate <= 0:
            raise ValueError("rate must be > 0")
        self.node, self.rate, self.loop, self.clock_topic = node, float(rate), loop, clock_topic
        self.reader = bag if isinstance(bag, BagReader) else BagReader(bag)
        self._own_reader = not isinstance(bag, BagReader)
        self.clock_period_ns = int(clock_period * 1e9)
        self.wait_for_subscribers, self.progress = wait_for_subscribers, progress
        self._warn = warn or _log.warning
        self._stop = threading.Event()
        t0, t1 = self.reader.time_range(start, duration)
        self.t0 = self.reader.start_time if t0 is None else t0
        self.t1 = self.reader.end_time + 1 if t1 is None else t1
        for w in self.reader.warnings:
            self._warn(w)

        infos = self.reader.topics()
        selected = set(self.reader.topic_names(topics))
        self.has_recorded_clock = clock and clock_topic in infos and infos[clock_topic].type == _CLOCK_TYPE
        if self.has_recorded_clock:
            selected.add(clock_topic)
        self.publishers: dict[str, object] = {}
        self.skipped: list[str] = []
        for topic in sorted(selected):
            info = infos[topic]
            try:
                if info.message_encoding != "cdr":
                    raise UnknownTypeError(f"message encoding {info.message_encoding!r}")
                cls = get_message_class(info.type)
            except UnknownTypeError as err:
                self._warn(f"skipping {topic}: {err}")
                self.skipped.append(topic)
                continue
            try:
                recorded = qos_profiles_from_yaml(info.offered_qos_profiles)
            except ValueError as err:
                self._warn(f"{topic}: {err}; publishing with the default QoS")
                recorded = []
            qos = adapt_offer_to_recorded_offers(topic, recorded)
            self.publishers[topic] = node.create_publisher(cls, topic, qos)
        if selected and not self.publishers:
            raise MissingTypesError(f"{self.reader.path}: none of the selected topics has an installed message type")
        self._clock_pub = None
        if clock and not self.has_recorded_clock:
            self._clock_pub = node.create_publisher(Clock, clock_topic, QoSProfile(depth=10))
        self.topics = [t for t in self.publishers]

    def stop(self) -> None:
        self._stop.set()

    def _wait_for_subscribers(self) -> None:
        if self.wait_for_subscribers <= 0:
            return
        deadline = time.monotonic() + self.wait_for_subscribers
        pubs = [p for t, p in self.publishers.items() if t != self.clock_topic]
        while time.monotonic() < deadline and not self._stop.is_set():
            if all(p.get_subscription_count() > 0 for p in pubs):
                return
            time.sleep(0.02)

    def _sleep_until(self, target: float) -> bool:
        while True:
            if self._stop.is_set():
                return False
            delay = target - time.monotonic()
            if delay <= 0.0002:
                return True
            time.sleep(min(delay, 0.1))

    def play(self) -> PlayResult:
        """Publish the window (repeatedly with loop=True) and return statistics."""
        self._wait_for_subscribers()
        t_start = time.monotonic()
        total = (self.t1 - self.t0) / 1e9
        published, passes = 0, 0
        pubs = self.publishers
        names = list(pubs)
        while not self._stop.is_set():
            wall0 = time.monotonic()
            count = 0
            last_clock = None
            next_progress = wall0
            for m in self.reader.messages(names, start_time=self.t0, end_time=self.t1):
                if not self._sleep_until(wall0 + (m.log_time - self.t0) / 1e9 / self.rate):
                    break
                if self._clock_pub is not None and (
                        last_clock is None or m.log_time - last_clock >= self.clock_period_ns):
                    self._clock_pub.publish(encode_clock(m.log_time))
                    last_clock = m.log_time
                pubs[m.topic].publish(m.data)
                count += 1
                if self.progress is not None:
                    now = time.monotonic()
                    if now >= next_progress:
                        next_progress = now + 0.5
                        self.progress(PlayProgress((m.log_time - self.t0) / 1e9, total, count, passes))
            published += count
            passes += 1
            if self.progress is not None:
                self.progress(PlayProgress(total, total, count, passes - 1))
            if not self.loop or count == 0:
                break
        return PlayResult(published, passes, time.monotonic() - t_start, list(self.skipped), self._stop.is_set())

    def _all_publishers(self) -> list:
        return list(self.publishers.values()) + ([self._clock_pub] if self._clock_pub else [])

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait until every reliable subscriber has acknowledged what was published (like
        rosbag2's player before it exits), so the last messages are not lost with the
        process; True if all were acknowledged within ``timeout_s``."""
        ok = True
        deadline = time.monotonic() + timeout_s
        for p in self._all_publishers():
            left = max(0.0, deadline - time.monotonic())
            try:
                ok = p.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))) and ok
            except Exception:   # best-effort publishers, a destroyed context
                pass
        return ok

    def close(self) -> None:
        self.flush()
        for p in self._all_publishers():
            try:
                self.node.destroy_publisher(p)
            except Exception:
                pass
        self.publishers = {}
        if self._own_reader:
            self.reader.close()
