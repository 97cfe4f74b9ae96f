"""rosbag2's bag information: the ``serialized_metadata`` of the ``rosbag2`` metadata record.

:func:`bag_metadata` builds it as rosbag2 Jazzy's ``YAML::convert<BagMetadata>::encode`` does
(metadata version 9, QoS in the string form, nested as a YAML list), :func:`serialize` lays it out
as ``YAML::Dump`` does, and :func:`parse` reads any version (the integer-QoS, string-embedded
form of version <= 8 included).  The same document, under ``rosbag2_bagfile_information``, is
``metadata.yaml`` of a rosbag2 bag directory (:func:`metadata_yaml`).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from . import qos as qos_yaml
from .yaml_emit import dump

VERSION = 9
STORAGE_IDENTIFIER = "mcap"
ROS_DISTRO = "jazzy"
#: rosbag2's "no message yet" starting time (std::chrono::time_point::max()).
NO_START = 0x7FFFFFFFFFFFFFFF
#: Keys of the document, in rosbag2's order.
KEYS = ("version", "storage_identifier", "duration", "starting_time", "message_count", "topics_with_message_count",
        "compression_format", "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro")
TOPIC_KEYS = ("name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash")


class MetadataFormatError(ValueError):
    """A ``serialized_metadata`` text that is not rosbag2 bag information."""


@dataclass
class TopicInfo:
    """One topic of the bag information."""

    name: str
    type: str
    serialization_format: str = "cdr"
    offered_qos_profiles: list = field(default_factory=list)
    type_description_hash: str = ""
    message_count: int = 0


def bag_metadata(topics: list[TopicInfo], *, file_name: str, starting_time_ns: int | None,
                 duration_ns: int, message_count: int, custom_data: Mapping[str, str] | None = None,
                 ros_distro: str = ROS_DISTRO) -> dict[str, Any]:
    """The bag information as an ordered dict (rosbag2 Jazzy's encode)."""
    start = NO_START if starting_time_ns is None else int(starting_time_ns)
    entries = [{"topic_metadata": {"name": t.name, "type": t.type,
                                   "serialization_format": t.serialization_format,
                                   "offered_qos_profiles": [qos_yaml.normalize(p) for p in t.offered_qos_profiles],
                                   "type_description_hash": t.type_description_hash},
                "message_count": int(t.message_count)} for t in topics]
    return {
        "version": VERSION,
        "storage_identifier": STORAGE_IDENTIFIER,
        "duration": {"nanoseconds": int(duration_ns)},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": int(message_count),
        "topics_with_message_count": entries,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{"path": file_name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": int(duration_ns)}, "message_count": int(message_count)}],
        "custom_data": dict(custom_data) if custom_data else None,
        "ros_distro": ros_distro,
    }


def serialize(metadata: Mapping[str, Any]) -> str:
    """``YAML::Dump`` layout of the bag information (the ``serialized_metadata`` value)."""
    return dump(metadata)


def metadata_yaml(metadata: Mapping[str, Any]) -> str:
    """The ``metadata.yaml`` of a rosbag2 bag directory holding this one file."""
    return dump({"rosbag2_bagfile_information": metadata}) + "\n"


def write_metadata_yaml(bag_file: Path, metadata: Mapping[str, Any]) -> Path | None:
    """Write ``metadata.yaml`` beside ``bag_file``; its path, or None (nothing written) when the
    directory's ``metadata.yaml`` is another bag's (names other files). OSError if unwritable."""
    target = Path(bag_file).parent / "metadata.yaml"
    if target.exists():
        try:
            names = parse(target.read_text()).get("relative_file_paths") or []
        except (OSError, UnicodeDecodeError, MetadataFormatError):
            names = []                     # unreadable: not a bag's, replaced
        if names and list(names) != [Path(bag_file).name]:
            return None
    target.write_text(metadata_yaml(metadata))
    return target


def parse(text: str) -> dict[str, Any]:
    """Bag information of any rosbag2 version; topics' ``offered_qos_profiles`` as profile lists.

    Raises MetadataFormatError for text that is not YAML or misses the documented keys.
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise MetadataFormatError(f"serialized_metadata is not YAML: {exc}") from None
    if isinstance(data, Mapping) and "rosbag2_bagfile_information" in data:
        data = data["rosbag2_bagfile_information"]
    if not isinstance(data, Mapping):
        raise MetadataFormatError("serialized_metadata is not a mapping")
    required = ("version", "storage_identifier", "duration", "starting_time", "message_count",
                "topics_with_message_count", "relative_file_paths")
    missing = [k for k in required if k not in data]
    if missing:
        raise MetadataFormatError(f"serialized_metadata misses {', '.join(missing)}")
    out = dict(data)
    topics = []
    for entry in data.get("topics_with_message_count") or []:
        tm = dict(entry.get("topic_metadata") or {})
        q = tm.get("offered_qos_profiles", "")
        try:
            tm["offered_qos_profiles"] = (qos_yaml.load_profiles(q) if isinstance(q, str)
                                          else [qos_yaml.normalize(p) for p in (q or [])])
        except qos_yaml.QosFormatError as exc:
            raise MetadataFormatError(f"topic {tm.get('name')}: {exc}") from None
        topics.append({"topic_metadata": tm, "message_count": int(entry.get("message_count", 0))})
    out["topics_with_message_count"] = topics
    return out
