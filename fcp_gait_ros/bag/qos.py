"""QoS profiles in rosbag2's YAML form (channel metadata ``offered_qos_profiles``, docs/bags.md).

Parsing (metadata version 9 and the integer form of <= 8) and the policy names are
``rosbags``' (``parse_qos``, ``dump_qos_v9``); ours is rosbag2's key order (rosbags sorts the
keys), Foxy's "infinity" durations, and ``Rosbag2QoS::adapt_request_to_offers`` (the
recorder's subscription) and ``adapt_offer_to_recorded_offers`` (the player's publishers).
A profile here is a dict of ints (durations in ns), as :func:`qos_profile_to_dict` makes it.
"""
from __future__ import annotations

import logging
from collections.abc import Iterable, Sequence
from typing import Any

import yaml
from rosbags.rosbag2 import ReaderError
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

__all__ = ["qos_profiles_to_yaml", "qos_profiles_from_yaml", "qos_profile_to_dict",
           "adapt_request_to_offers", "adapt_offer_to_recorded_offers"]

_log = logging.getLogger("fcp_gait_ros.bag.qos")

_INFINITE_NS = 0x7FFFFFFFFFFFFFFF  # RMW_DURATION_INFINITE = {9223372036, 854775807}
_FOXY_INFINITIES = {(0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")
#: Rosbag2QoS{}: rclcpp::QoS(rmw_qos_profile_default.depth): keep_last 10, reliable, volatile
_DEFAULT = {"history": 1, "depth": 10, "reliability": 1, "durability": 2, "deadline": 0,
            "lifespan": 0, "liveliness": 0, "liveliness_lease_duration": 0,
            "avoid_ros_namespace_conventions": False}


def _ns(value: Any) -> int:
    """A duration (rclpy Duration, ns, {sec, nsec} or rosbags' QosTime) in ns."""
    if hasattr(value, "nanoseconds"):
        return int(value.nanoseconds)
    if isinstance(value, dict):
        value = (value.get("sec", 0), value.get("nsec", 0))
    if isinstance(value, tuple):
        return _INFINITE_NS if tuple(value) in _FOXY_INFINITIES else value[0] * 10**9 + value[1]
    return int(value or 0)


def qos_profile_to_dict(profile: Any) -> dict:
    """An rclpy ``QoSProfile``, a rosbags ``Qos`` or a dict of the fields -> dict of ints
    (ns for durations); missing fields are rosbag2's defaults."""
    get = profile.get if isinstance(profile, dict) else (lambda k, d: getattr(profile, k, d))
    out = {}
    for k, default in _DEFAULT.items():
        v = get(k, None)
        v = default if v is None else getattr(v, "value", v)     # (an enum: its value)
        out[k] = _ns(v) if k in _DURATIONS else type(default)(v)
    return out


def qos_profiles_to_yaml(profiles: Iterable[Any]) -> str:
    """rosbag2_storage::serialize_rclcpp_qos_vector(profiles, version=9), byte for byte."""
    items = [{k: {"sec": v // 10**9, "nsec": v % 10**9} if k in _DURATIONS else v
              for k, v in qos_profile_to_dict(p).items()} for p in profiles]
    return yaml.safe_dump(dump_qos_v9(parse_qos(items)), sort_keys=False).strip()


def qos_profiles_from_yaml(text: str) -> list[dict]:
    """rosbag2_storage::to_rclcpp_qos_vector: the YAML string -> list of dicts as
    :func:`qos_profile_to_dict` returns them.  Raises ValueError on a malformed string."""
    if not text or not text.strip():
        return []
    try:
        return [qos_profile_to_dict(q) for q in parse_qos(text)]
    except (ReaderError, KeyError, TypeError, ValueError) as err:
        raise ValueError(f"offered_qos_profiles is not rosbag2's QoS YAML: {err}") from None


def _to_rclpy(d: dict):
    from rclpy.duration import Duration  # rclpy only here: the writer uses this module without it
    from rclpy.qos import QoSProfile
    return QoSProfile(**{k: Duration(nanoseconds=v) if k in _DURATIONS else v for k, v in d.items()})


def adapt_request_to_offers(topic: str, offers: Sequence[Any]):
    """Subscription QoS for a topic (rosbag2 Rosbag2QoS::adapt_request_to_offers): keep_last
    10; reliable only if every publisher is reliable; transient_local only if every
    publisher is.  ``offers``: rclpy QoSProfiles or dicts.  Returns an rclpy QoSProfile."""
    d = dict(_DEFAULT)
    offers = [qos_profile_to_dict(o) for o in offers]
    reliable = sum(o["reliability"] == 1 for o in offers)
    transient = sum(o["durability"] == 1 for o in offers)
    if reliable != len(offers):
        if reliable:
            _log.warning("some, but not all, publishers on %s are reliable: subscribing best effort", topic)
        d["reliability"] = 2
    if offers and transient == len(offers):
        d["durability"] = 1
    elif transient:
        _log.warning("some, but not all, publishers on %s are transient_local: subscribing volatile", topic)
    return _to_rclpy(d)


def adapt_offer_to_recorded_offers(topic: str, recorded: Sequence[dict]):
    """Publisher QoS for playback (Rosbag2QoS::adapt_offer_to_recorded_offers): the recorded
    profile with history keep_last 10 if all recorded publishers agree on the policies that
    affect compatibility (reliability, durability, deadline, liveliness, lease duration),
    else the rosbag2 default (with a warning)."""
    keys = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")
    if recorded and all(p[k] == recorded[0][k] for p in recorded for k in keys):
        return _to_rclpy({**recorded[0], "history": 1, "depth": _DEFAULT["depth"]})
    if recorded:
        _log.warning("not all original publishers on %s offered the same QoS: "
                     "publishing with the default profile", topic)
    return _to_rclpy(dict(_DEFAULT))
