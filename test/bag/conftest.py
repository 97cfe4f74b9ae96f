"""Helpers of the recording tests: two independent readers and field-by-field comparison.

Reader 1 is ``mcap``'s own reader with ``mcap_ros2``'s CDR decoder (no rclpy); reader 2 is
:class:`circhyd_ros.bag.reader.BagReader` with ``rclpy.serialization.deserialize_message``.
"""
from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import pytest


def to_plain(value):
    """A ROS message (rclpy class or mcap_ros2 SimpleNamespace-like) as nested plain Python."""
    if isinstance(value, (bool, int, str)) or value is None:
        return value
    if isinstance(value, float):
        return value
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    if hasattr(value, "get_fields_and_field_types"):
        return {f: to_plain(getattr(value, f)) for f in value.get_fields_and_field_types()}
    if hasattr(value, "__slots__") and not isinstance(value, (list, tuple)):
        return {f: to_plain(getattr(value, f)) for f in value.__slots__}
    if hasattr(value, "__dict__") and not hasattr(value, "tolist"):
        return {k: to_plain(v) for k, v in vars(value).items() if not k.startswith("_")}
    if hasattr(value, "tolist"):
        return [to_plain(v) for v in value.tolist()]
    try:
        return [to_plain(v) for v in value]
    except TypeError:
        return value


def plain_equal(a, b) -> bool:
    """Deep equality of :func:`to_plain` values (NaN equals NaN; bytes equal int lists)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(plain_equal(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(plain_equal(x, y) for x, y in zip(a, b))
    if isinstance(a, int) and isinstance(b, list) and b == [a] or isinstance(b, int) and isinstance(a, list) and a == [b]:
        return True                                    # a ROS ``byte``: bytes of one in rclpy, an int in mcap_ros2
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if isinstance(a, bytes) or isinstance(b, bytes):
        return list(a) == list(b)
    if isinstance(a, str) and isinstance(b, (bytes, list)) or isinstance(b, str) and isinstance(a, (bytes, list)):
        return False
    return a == b


def read_with_mcap(path) -> list[tuple[str, int, int, object]]:
    """(topic, log_time, publish_time, decoded) via mcap's reader + mcap_ros2's decoder."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out = []
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            out.append((channel.topic, message.log_time, message.publish_time, decoded))
    return out


def read_with_rclpy(path) -> list[tuple[str, int, int, object]]:
    """(topic, log_time, publish_time, message) via BagReader + rclpy deserialization."""
    from rclpy.serialization import deserialize_message

    from circhyd_ros.bag.reader import BagReader
    from circhyd_ros.bag.schema import message_class

    reader = BagReader(path)
    classes = {}
    out = []
    for m in reader.messages():
        cls = classes.get(m.channel.type) or classes.setdefault(m.channel.type, message_class(m.channel.type))
        out.append((m.topic, m.log_time, m.publish_time, deserialize_message(m.data, cls)))
    assert reader.report.ok, reader.report.describe()
    return out


def python_env() -> dict:
    env = dict(os.environ)
    root = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


PYTHON = sys.executable


@pytest.fixture
def h():
    """A :class:`~test.ros.conftest.RosHarness` (nodes, executor), closed after the test."""
    from test.ros.conftest import RosHarness

    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()
