"""QoS profiles as rosbag2 stores them in ``offered_qos_profiles`` (channel metadata, bag metadata).

A profile here is a plain dict with rosbag2's nine keys::

    history, depth, reliability, durability, deadline, lifespan, liveliness,
    liveliness_lease_duration, avoid_ros_namespace_conventions

with policies as rmw's strings (``keep_last``, ``reliable``, ``volatile``, ``automatic``...) and
durations as ``{"sec": int, "nsec": int}``; infinity is rmw's ``{sec: 9223372036, nsec:
854775807}``.  :func:`dump_profiles` writes what rosbag2 Jazzy writes (metadata version 9: the
string form, ``YAML::Dump`` layout); :func:`load_profiles` reads that and the older integer form
(rosbag2 <= Iron, e.g. ``only_topics.mcap``), and maps the Foxy-era "infinite" durations to
infinity as rosbag2 does.  :func:`to_rclpy` / :func:`from_rclpy` convert to and from
``rclpy.qos.QoSProfile`` (rclpy imported lazily); :func:`load_overrides` reads rosbag2's
``--qos-profile-overrides-path`` file.
"""
from __future__ import annotations

from typing import Any, Iterable, Mapping

import yaml

from .yaml_emit import dump

KEYS = ("history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
        "liveliness_lease_duration", "avoid_ros_namespace_conventions")
DURATION_KEYS = ("deadline", "lifespan", "liveliness_lease_duration")

#: rmw enum values -> rmw_qos_*_policy_to_str (UNKNOWN written as "unknown", as rosbag2 does).
HISTORY = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY = {0: "system_default", 1: "reliable", 2: "best_effort", 3: "unknown", 4: "best_available"}
DURABILITY = {0: "system_default", 1: "transient_local", 2: "volatile", 3: "unknown", 4: "best_available"}
LIVELINESS = {0: "system_default", 1: "automatic", 2: "manual_by_node", 3: "manual_by_topic", 4: "unknown",
              5: "best_available"}
_POLICIES = {"history": HISTORY, "reliability": RELIABILITY, "durability": DURABILITY, "liveliness": LIVELINESS}

INFINITE_NS = 0x7FFFFFFFFFFFFFFF
INFINITE = {"sec": 9223372036, "nsec": 854775807}
#: "Infinity" of RMW implementations before RMW_DURATION_INFINITE (Foxy bags): read as infinite.
_FOXY_INFINITE = ({"sec": 9223372036, "nsec": 854775807}, {"sec": 0x7FFFFFFF, "nsec": 0xFFFFFFFF},
                  {"sec": 0x7FFFFFFF, "nsec": 0x7FFFFFFF})


class QosFormatError(ValueError):
    """An ``offered_qos_profiles`` text that is not a rosbag2 QoS list."""


def duration_from_ns(ns: int) -> dict[str, int]:
    sec, nsec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def duration_to_ns(d: Mapping[str, int]) -> int:
    d = {"sec": int(d["sec"]), "nsec": int(d["nsec"])}
    if d in _FOXY_INFINITE:
        return INFINITE_NS
    return min(d["sec"] * 1_000_000_000 + d["nsec"], INFINITE_NS)


def default_profile() -> dict[str, Any]:
    """rosbag2's default (rclcpp::QoS(10)): keep_last 10, reliable, volatile, infinite durations."""
    return {"history": "keep_last", "depth": 10, "reliability": "reliable", "durability": "volatile",
            "deadline": dict(INFINITE), "lifespan": dict(INFINITE), "liveliness": "system_default",
            "liveliness_lease_duration": dict(INFINITE), "avoid_ros_namespace_conventions": False}


def _policy_name(key: str, value: Any) -> str:
    table = _POLICIES[key]
    if isinstance(value, bool):
        raise QosFormatError(f"{key}: {value!r} is not a policy")
    if isinstance(value, int):
        if value not in table:
            raise QosFormatError(f"{key}: unknown policy value {value}")
        return table[value]
    name = str(value).strip().lower()
    if name not in table.values():
        raise QosFormatError(f"{key}: unknown policy {value!r}")
    return name


def normalize(profile: Mapping[str, Any]) -> dict[str, Any]:
    """A profile (either form) as the canonical string-form dict; QosFormatError if keys are missing."""
    missing = [k for k in KEYS if k not in profile]
    if missing:
        raise QosFormatError(f"QoS profile misses {', '.join(missing)}")
    out: dict[str, Any] = {}
    for key in KEYS:
        value = profile[key]
        if key in _POLICIES:
            out[key] = _policy_name(key, value)
        elif key in DURATION_KEYS:
            if not isinstance(value, Mapping) or "sec" not in value or "nsec" not in value:
                raise QosFormatError(f"{key}: expected {{sec, nsec}}, got {value!r}")
            out[key] = duration_from_ns(duration_to_ns(value)) if duration_to_ns(value) != INFINITE_NS \
                else dict(INFINITE)
        elif key == "depth":
            out[key] = int(value)
        else:
            out[key] = bool(value)
    return out


def dump_profiles(profiles: Iterable[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` string rosbag2 Jazzy writes (no trailing newline)."""
    return dump([normalize(p) for p in profiles])


def load_profiles(text: str) -> list[dict[str, Any]]:
    """Profiles from an ``offered_qos_profiles`` text, integer (<= v8) or string (v9) form."""
    if text is None or text.strip() == "":
        return []
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise QosFormatError(f"offered_qos_profiles is not YAML: {exc}") from None
    if data is None:
        return []
    if not isinstance(data, list):
        raise QosFormatError("offered_qos_profiles must be a YAML sequence")
    return [normalize(p) if isinstance(p, Mapping) else _bad(p) for p in data]


def _bad(p):
    raise QosFormatError(f"QoS profile must be a mapping, got {p!r}")


def adapt_offer(profiles: list[Mapping[str, Any]]) -> dict[str, Any]:
    """The profile rosbag2 play offers for a topic recorded with ``profiles``.

    rosbag2's ``adapt_offer_to_recorded_offers``: the first recorded profile (with keep_last 10
    history) if all agree on the compatibility policies, else the default profile.
    """
    if not profiles:
        return default_profile()
    ps = [normalize(p) for p in profiles]
    keys = ("reliability", "durability", "deadline", "liveliness", "liveliness_lease_duration")
    if all(all(p[k] == ps[0][k] for k in keys) for p in ps[1:]):
        out = dict(ps[0])
        out["history"], out["depth"] = "keep_last", 10
        return out
    return default_profile()


def load_overrides(text: str) -> dict[str, dict[str, Any]]:
    """Profiles by topic from rosbag2's ``--qos-profile-overrides-path`` YAML (a mapping of topic
    names to policies, e.g. ``/valve_command: {reliability: best_effort, depth: 100}``).

    As rosbag2 does, a policy not given takes rosbag2's default (:func:`default_profile`), not
    the recorded one; durations need both ``sec`` and ``nsec``.  A name without a leading ``/``
    is taken as absolute.  QosFormatError for anything else.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise QosFormatError(f"not YAML: {exc}") from None
    if data is None:
        return {}
    if not isinstance(data, Mapping):
        raise QosFormatError("expected a mapping of topic names to QoS policies")
    out: dict[str, dict[str, Any]] = {}
    for topic, policies in data.items():
        if not isinstance(policies, Mapping):
            raise QosFormatError(f"{topic}: expected a mapping of QoS policies, got {policies!r}")
        unknown = sorted(set(map(str, policies)) - set(KEYS))
        if unknown:
            raise QosFormatError(f"{topic}: unknown QoS policy {', '.join(unknown)} (known: {', '.join(KEYS)})")
        try:
            profile = normalize({**default_profile(), **policies})
        except (ValueError, TypeError) as exc:
            raise QosFormatError(f"{topic}: {exc}") from None
        name = str(topic)
        out[name if name.startswith("/") else "/" + name] = profile
    return out


def from_rclpy(qos) -> dict[str, Any]:
    """A profile dict from an rclpy QoSProfile (e.g. ``TopicEndpointInfo.qos_profile``)."""
    def d(x):
        return dict(INFINITE) if x.nanoseconds >= INFINITE_NS else duration_from_ns(x.nanoseconds)
    return {"history": HISTORY[int(qos.history)], "depth": int(qos.depth),
            "reliability": RELIABILITY[int(qos.reliability)], "durability": DURABILITY[int(qos.durability)],
            "deadline": d(qos.deadline), "lifespan": d(qos.lifespan),
            "liveliness": LIVELINESS[int(qos.liveliness)],
            "liveliness_lease_duration": d(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions)}


def to_rclpy(profile: Mapping[str, Any]):
    """An rclpy QoSProfile from a profile dict; unknown/system-default history becomes keep_last."""
    from rclpy.duration import Duration
    from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                           ReliabilityPolicy)

    p = normalize(profile)
    inv = {k: {v: i for i, v in table.items()} for k, table in _POLICIES.items()}
    history = inv["history"][p["history"]]
    depth = p["depth"]
    if history not in (1, 2) or (history == 1 and depth <= 0):
        history, depth = 1, max(depth, 10)

    def pol(enum, key):
        value = inv[key][p[key]]
        return enum(value) if value in {e.value for e in enum} and p[key] != "unknown" else enum.SYSTEM_DEFAULT

    kwargs = dict(history=HistoryPolicy(history), depth=depth,
                  reliability=pol(ReliabilityPolicy, "reliability"), durability=pol(DurabilityPolicy, "durability"),
                  liveliness=pol(LivelinessPolicy, "liveliness"),
                  avoid_ros_namespace_conventions=p["avoid_ros_namespace_conventions"])
    for key in DURATION_KEYS:
        ns = duration_to_ns(p[key])
        if ns < INFINITE_NS:
            kwargs[key] = Duration(nanoseconds=ns)   # infinite: left unspecified (= infinite)
    return QoSProfile(**kwargs)
