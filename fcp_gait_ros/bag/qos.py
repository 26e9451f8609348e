"""QoS profiles in rosbag2's YAML form (channel metadata ``offered_qos_profiles``).

Port of rosbag2 ``jazzy`` ``rosbag2_storage/src/rosbag2_storage/qos.cpp``:

* ``serialize_rclcpp_qos_vector(profiles)`` (metadata version 9, the default in Jazzy) is
  ``YAML::Dump`` of a block sequence of maps, keys in this order: history, depth,
  reliability, durability, deadline {sec, nsec}, lifespan {sec, nsec}, liveliness,
  liveliness_lease_duration {sec, nsec}, avoid_ros_namespace_conventions.  Policies are the
  strings of ``rmw/qos_string_conversions.c`` (``keep_last``, ``reliable``, ``volatile``,
  ``automatic``...) and ``unknown`` for the UNKNOWN values (what DDS discovery reports for
  a remote publisher's history, with depth 0).  Durations are ``rmw_time_t``
  (``sec: 9223372036`` / ``nsec: 854775807`` is RMW_DURATION_INFINITE).  yaml-cpp's
  Dump writes no trailing newline; an empty list is ``[]``.
* ``to_rclcpp_qos_vector`` reads both that form and the integer form of metadata version
  <= 8 (Humble/Iron bags), translating the old "infinity" values of Foxy.
* ``Rosbag2QoS::adapt_request_to_offers`` (the recorder's subscription QoS) and
  ``Rosbag2QoS::adapt_offer_to_recorded_offers`` (the player's publisher QoS).
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from typing import Any

import yaml

__all__ = ["qos_profiles_to_yaml", "qos_profiles_from_yaml", "qos_profile_to_dict",
           "adapt_request_to_offers", "adapt_offer_to_recorded_offers"]

_log = logging.getLogger("fcp_gait_ros.bag.qos")

# enum values of rmw/types.h (and rclpy.qos)
_HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
_RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown",
                4: "best_available"}
_DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown",
               4: "best_available"}
_LIVELINESS = {0: "system_default", 1: "automatic", 3: "manual_by_topic", 4: "unknown",
               5: "best_available"}
_INFINITE_NS = 0x7FFFFFFFFFFFFFFF  # RMW_DURATION_INFINITE = {9223372036, 854775807}
# Foxy-era "infinity" values translated to RMW_DURATION_INFINITE on reading (qos.cpp)
_FOXY_INFINITIES = {(0x7FFFFFFFFFFFFFFF // 10**9, 0x7FFFFFFFFFFFFFFF % 10**9),
                    (0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}
_DEFAULT_DEPTH = 10  # rmw_qos_profile_default.depth

_KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan",
         "liveliness", "liveliness_lease_duration", "avoid_ros_namespace_conventions")


def _ns(value: Any) -> int:
    if value is None:
        return 0
    if hasattr(value, "nanoseconds"):
        return int(value.nanoseconds)
    if isinstance(value, dict):
        return int(value.get("sec", 0)) * 10**9 + int(value.get("nsec", 0))
    return int(value)


def _rmw_time(ns: int) -> tuple[int, int]:
    return ns // 10**9, ns % 10**9


def qos_profile_to_dict(profile: Any) -> dict:
    """An rclpy ``QoSProfile`` (or a dict of its fields) -> dict of ints (ns for durations)."""
    get = profile.get if isinstance(profile, dict) else (lambda k, d=None: getattr(profile, k, d))
    return {
        "history": int(get("history", 1)),
        "depth": int(get("depth", _DEFAULT_DEPTH)),
        "reliability": int(get("reliability", 1)),
        "durability": int(get("durability", 2)),
        "deadline": _ns(get("deadline", 0)),
        "lifespan": _ns(get("lifespan", 0)),
        "liveliness": int(get("liveliness", 1)),
        "liveliness_lease_duration": _ns(get("liveliness_lease_duration", 0)),
        "avoid_ros_namespace_conventions": bool(get("avoid_ros_namespace_conventions", False)),
    }


def qos_profiles_to_yaml(profiles: Iterable[Any]) -> str:
    """rosbag2_storage::serialize_rclcpp_qos_vector(profiles, version=9), byte for byte."""
    lines: list[str] = []
    for profile in profiles:
        d = qos_profile_to_dict(profile)
        entry = [
            f"history: {_HISTORY.get(d['history'], 'unknown')}",
            f"depth: {d['depth']}",
            f"reliability: {_RELIABILITY.get(d['reliability'], 'unknown')}",
            f"durability: {_DURABILITY.get(d['durability'], 'unknown')}",
        ]
        for key in ("deadline", "lifespan"):
            sec, nsec = _rmw_time(d[key])
            entry += [f"{key}:", f"  sec: {sec}", f"  nsec: {nsec}"]
        entry.append(f"liveliness: {_LIVELINESS.get(d['liveliness'], 'unknown')}")
        sec, nsec = _rmw_time(d["liveliness_lease_duration"])
        entry += ["liveliness_lease_duration:", f"  sec: {sec}", f"  nsec: {nsec}"]
        entry.append("avoid_ros_namespace_conventions: "
                     f"{'true' if d['avoid_ros_namespace_conventions'] else 'false'}")
        lines.append("- " + entry[0])
        lines.extend("  " + e for e in entry[1:])
    return "\n".join(lines) if lines else "[]"


def _policy(value: Any, table: dict[int, str]) -> int:
    if isinstance(value, bool):
        raise ValueError(f"bad QoS policy value {value!r}")
    if isinstance(value, int):
        return value
    reverse = {v: k for k, v in table.items()}
    return reverse[str(value).strip().lower()]


def _time_ns(node: Any) -> int:
    if not isinstance(node, dict):
        raise ValueError(f"bad QoS duration {node!r}")
    sec, nsec = int(node.get("sec", 0)), int(node.get("nsec", 0))
    if (sec, nsec) in _FOXY_INFINITIES:
        return _INFINITE_NS
    return sec * 10**9 + nsec


def qos_profiles_from_yaml(text: str) -> list[dict]:
    """rosbag2_storage::to_rclcpp_qos_vector: the YAML string -> list of dicts as
    :func:`qos_profile_to_dict` returns them.  Raises ValueError on a malformed string."""
    if not text or not text.strip():
        return []
    try:
        node = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise ValueError(f"offered_qos_profiles is not YAML: {err}") from None
    if node is None:
        return []
    if not isinstance(node, list):
        raise ValueError("offered_qos_profiles is not a YAML sequence")
    out = []
    for item in node:
        if not isinstance(item, dict):
            raise ValueError("offered_qos_profiles entry is not a map")
        try:
            out.append({
                "history": _policy(item["history"], _HISTORY),
                "depth": int(item.get("depth", 0)),
                "reliability": _policy(item["reliability"], _RELIABILITY),
                "durability": _policy(item["durability"], _DURABILITY),
                "deadline": _time_ns(item["deadline"]),
                "lifespan": _time_ns(item["lifespan"]),
                "liveliness": _policy(item["liveliness"], _LIVELINESS),
                "liveliness_lease_duration": _time_ns(item["liveliness_lease_duration"]),
                "avoid_ros_namespace_conventions":
                    bool(item.get("avoid_ros_namespace_conventions", False)),
            })
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"offered_qos_profiles entry is incomplete: {err}") from None
    return out


def _to_rclpy(d: dict):
    from rclpy.duration import Duration  # rclpy only here: the writer uses this module without it
    from rclpy.qos import QoSProfile
    kwargs = dict(
        history=d["history"], depth=d["depth"], reliability=d["reliability"],
        durability=d["durability"], liveliness=d["liveliness"],
        avoid_ros_namespace_conventions=d["avoid_ros_namespace_conventions"])
    for key in ("deadline", "lifespan", "liveliness_lease_duration"):
        kwargs[key] = Duration(nanoseconds=d[key])
    return QoSProfile(**kwargs)


def _default_dict() -> dict:
    # Rosbag2QoS{}: rclcpp::QoS(rmw_qos_profile_default.depth) = keep_last 10, reliable,
    # volatile, deadline/lifespan/lease 0 (default), liveliness system_default
    return {"history": 1, "depth": _DEFAULT_DEPTH, "reliability": 1, "durability": 2,
            "deadline": 0, "lifespan": 0, "liveliness": 0, "liveliness_lease_duration": 0,
            "avoid_ros_namespace_conventions": False}


def adapt_request_to_offers(topic: str, offers: Sequence[Any]):
    """Subscription QoS for a topic (rosbag2 Rosbag2QoS::adapt_request_to_offers): keep_last
    10; reliable only if every publisher is reliable; transient_local only if every
    publisher is.  ``offers``: rclpy QoSProfiles or dicts.  Returns an rclpy QoSProfile."""
    d = _default_dict()
    offers = [qos_profile_to_dict(o) for o in offers]
    if offers:
        reliable = sum(1 for o in offers if o["reliability"] == 1)
        transient = sum(1 for o in offers if o["durability"] == 1)
        if reliable != len(offers):
            if reliable:
                _log.warning("some, but not all, publishers on %s are reliable: "
                             "subscribing best effort", topic)
            d["reliability"] = 2
        if transient == len(offers):
            d["durability"] = 1
        elif transient:
            _log.warning("some, but not all, publishers on %s are transient_local: "
                         "subscribing volatile", topic)
    return _to_rclpy(d)


def adapt_offer_to_recorded_offers(topic: str, recorded: Sequence[dict]):
    """Publisher QoS for playback (Rosbag2QoS::adapt_offer_to_recorded_offers): the recorded
    profile with history keep_last 10 if all recorded publishers agree on the policies that
    affect compatibility (reliability, durability, deadline, liveliness, lease duration),
    else the rosbag2 default (with a warning)."""
    if not recorded:
        return _to_rclpy(_default_dict())
    keys = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")
    ref = recorded[0]
    if all(all(p[k] == ref[k] for k in keys) for p in recorded[1:]):
        d = dict(ref)
        d["history"], d["depth"] = 1, _DEFAULT_DEPTH
        return _to_rclpy(d)
    _log.warning("not all original publishers on %s offered the same QoS: "
                 "publishing with the default profile", topic)
    return _to_rclpy(_default_dict())
