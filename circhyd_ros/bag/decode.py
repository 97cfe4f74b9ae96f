"""Decoding the CDR messages of a recording's channels (no rclpy): generic and fast.

:func:`message_decoder` decodes any message of a channel from the ``ros2msg`` schema recorded
with it (``mcap_ros2``'s dynamic types): the slow, general path.  :class:`FixedLayout` is the
fast path of the loop's topics (JointState, Float64, labelled Float64MultiArray): messages laid
out as a decoded one hold their numbers at the same offsets, and a block of them is read with
numpy (see :meth:`~circhyd_ros.bag.reader.BagReader.batches`).
"""
from __future__ import annotations

import struct
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from .reader import ChannelInfo

ENCAPSULATION_LE = b"\x00\x01"


class UndecodableChannel(ValueError):
    """A channel without a ros2msg schema the decoder can parse (the message says why)."""


def message_decoder(channel: ChannelInfo) -> Callable[[bytes], Any]:
    """A function turning one CDR message of ``channel`` into an object with its fields."""
    from mcap_ros2._dynamic import generate_dynamic

    if not channel.type or not channel.schema_text or channel.schema_encoding != "ros2msg":
        raise UndecodableChannel(f"{channel.topic} has no ros2msg schema to decode it with")
    if channel.message_encoding != "cdr":
        raise UndecodableChannel(f"{channel.topic}: message encoding {channel.message_encoding!r} is not cdr")
    try:
        return generate_dynamic(channel.type, channel.schema_text)[channel.type]
    except Exception as exc:  # noqa: BLE001 - a schema mcap_ros2 cannot parse
        raise UndecodableChannel(f"{channel.topic}: its schema {channel.type} cannot be parsed ({exc})") from None


def array_labels(msg) -> list[str] | None:
    """The element names of a labelled Float64MultiArray: one dimension whose label lists them
    comma-separated, or one labelled dimension per element; None otherwise."""
    dims = list(getattr(msg.layout, "dim", []) or [])
    n = len(msg.data)
    if len(dims) == 1 and dims[0].label:
        names = [s.strip() for s in dims[0].label.split(",")]
        if len(names) == n:
            return names
    if dims and len(dims) == n and all(d.label for d in dims):
        return [d.label.strip() for d in dims]
    return None


@dataclass(frozen=True)
class FixedLayout:
    """Messages of one channel laid out byte for byte as a decoded one, but for their numbers.

    ``template`` is a message's bytes, ``fields`` the (name, offset, numpy dtype) of the numbers
    read from it; a message of the same size whose other bytes equal the template's holds its
    numbers at the same offsets, so a block of such messages (rows of a uint8 matrix) is
    decoded with a few numpy operations instead of one decoder call per message.
    """

    template: np.ndarray
    fields: tuple[tuple[str, int, str], ...]
    constant: np.ndarray        # indices of the bytes that must equal the template's

    @classmethod
    def of(cls, data, fields: Sequence[tuple[str, int, str]]) -> "FixedLayout":
        template = np.frombuffer(bytes(data), dtype=np.uint8)
        variable = np.zeros(template.size, dtype=bool)
        for _, offset, dtype in fields:
            variable[offset:offset + np.dtype(dtype).itemsize] = True
        return cls(template, tuple(fields), np.flatnonzero(~variable))

    @property
    def size(self) -> int:
        return self.template.size

    def matches(self, rows: np.ndarray) -> np.ndarray:
        """Which rows (messages of :attr:`size` bytes) have this layout."""
        return np.all(rows[:, self.constant] == self.template[self.constant], axis=1)

    def values(self, rows: np.ndarray) -> dict[str, np.ndarray]:
        """The numbers of rows that :meth:`matches`, by field name."""
        out = {}
        for name, offset, dtype in self.fields:
            width = np.dtype(dtype).itemsize
            out[name] = np.ascontiguousarray(rows[:, offset:offset + width]).view(dtype)[:, 0]
        return out


def labelled_array_layout(data, msg, names: Sequence[str]) -> FixedLayout | None:
    """The layout of a Float64MultiArray message (``data``, decoded ``msg``, element ``names``):
    its data sequence is the last field, so its n doubles are the last 8 n bytes (little-endian
    CDR only); None if the bytes do not show that."""
    n = len(msg.data)
    cut = len(data) - 8 * n
    if n == 0 or len(names) != n or cut < 4 or bytes(data[:2]) != ENCAPSULATION_LE:
        return None
    if bytes(data[cut:]) != struct.pack(f"<{n}d", *msg.data):
        return None
    return FixedLayout.of(data, [(name, cut + 8 * i, "<f8") for i, name in enumerate(names)])


def float64_layout(data) -> FixedLayout | None:
    """The layout of a std_msgs/Float64 message: ``data`` after the 4-byte header."""
    if len(data) != 12 or bytes(data[:2]) != ENCAPSULATION_LE:
        return None
    return FixedLayout.of(data, [("data", 4, "<f8")])


def joint_state_layout(data) -> FixedLayout | None:
    """The layout of a sensor_msgs/JointState message: ``sec``, ``nanosec`` and the first
    element of each non-empty array (``position``, ``velocity``, ``effort``)."""
    from ..ros.cdr import ARRAYS, MalformedMessage, decode_joint_state

    try:
        msg = decode_joint_state(bytes(data))
    except MalformedMessage:
        return None
    if bytes(data[:2]) != ENCAPSULATION_LE:
        return None
    pos = 8 + 4 + len(msg.frame_id.encode()) + 1       # after the stamp and frame_id (from the header's end)
    pos += -pos % 4 + 4                                  # name count
    for name in msg.name:
        pos += -pos % 4 + 4 + len(name.encode()) + 1
    fields = [("sec", 4, "<i4"), ("nanosec", 8, "<u4")]
    for array in ARRAYS:
        values = getattr(msg, array)
        pos += -pos % 4 + 4                              # element count
        if values:
            pos += -pos % 8
            fields.append((array, 4 + pos, "<f8"))
            pos += 8 * len(values)
    if 4 + pos != len(data):
        return None
    layout = FixedLayout.of(data, fields)
    got = layout.values(layout.template[None, :])
    if any(float(got[a][0]) != getattr(msg, a)[0] and getattr(msg, a)[0] == getattr(msg, a)[0]
           for a in ARRAYS if a in got):
        return None
    return layout
