"""The wire format (CDR) of the loop's message types, encoded and decoded without rclpy.

Why: at 1 kHz in Python, turning a ``sensor_msgs/JointState`` into a Python message object and
back costs more than everything else the filter does with it (``benchmarks/bench_messages.py``
prints the figures: a publish and take of a typed JointState costs about three times a
serialized one). The loop's nodes therefore take ``measured_joint_states``, ``joint_states``
and ``valve_command`` as serialized bytes (``raw=True`` subscriptions) and publish bytes built
here, and so do the labelled ``std_msgs/Float64MultiArray`` topics (ground truth, controller
diagnostics) and ``/clock``; on the wire nothing changes — any ROS 2 node, ``ros2 topic echo`` or ``ros2 bag`` reads
them as ordinary typed messages.

Format: the 4-byte encapsulation header (``00 01 00 00``: plain CDR, little-endian; ``00 00``
big-endian is decoded too), then the fields in declaration order, each primitive aligned to its
size counted from the end of that header; a string is a uint32 length counting its NUL, the
bytes and the NUL; a sequence is a uint32 count and the elements. Encoders write zero padding
(rclpy's may leave garbage there: compare decoded messages, never bytes).

Bad input never raises anything but :class:`MalformedMessage` (a ValueError): truncated data,
counts beyond the data, a string without its NUL or not UTF-8, an unknown encapsulation.
"""
from __future__ import annotations

import struct
from typing import NamedTuple, Sequence

ENCAPSULATION_LE = b"\x00\x01\x00\x00"
_HEADER = 4                       # encapsulation header bytes; alignment counts from its end
_FLOAT64 = struct.Struct("<4sd")  # std_msgs/Float64: header, data
_CLOCK = struct.Struct("<4siI")   # rosgraph_msgs/Clock: header, clock.sec, clock.nanosec
_MAX_FRAME_ID_LAYOUTS = 8         # encoder layouts a writer caches (one per frame_id seen)

#: JointState's array fields, in wire order.
ARRAYS = ("position", "velocity", "effort")


class MalformedMessage(ValueError):
    """Serialized bytes that are not a valid message of the expected type."""


class JointStateView(NamedTuple):
    """A decoded sensor_msgs/JointState: the fields the loop reads, as plain Python values."""

    sec: int
    nanosec: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]

    @property
    def stamp_ns(self) -> int:
        """header.stamp in integer nanoseconds."""
        return self.sec * 1_000_000_000 + self.nanosec


# -- decoding ------------------------------------------------------------------------------
def _byte_order(data: bytes) -> str:
    if len(data) < _HEADER or data[0] != 0 or data[1] not in (0, 1):
        raise MalformedMessage(f"not a plain-CDR payload (encapsulation {bytes(data[:_HEADER]).hex() or 'missing'})")
    return "<" if data[1] == 1 else ">"


class _Reader:
    """Reads aligned primitives from a CDR payload; every overrun is a :class:`MalformedMessage`."""

    __slots__ = ("data", "pos", "order")

    def __init__(self, data: bytes):
        self.order = _byte_order(data)
        self.data = data
        self.pos = _HEADER

    def _take(self, code: str, size: int, count: int = 1) -> tuple:
        """``count`` primitives of struct ``code`` (``size`` bytes each), aligned to ``size``."""
        self.pos += -(self.pos - _HEADER) % size
        end = self.pos + size * count
        if end > len(self.data):
            raise MalformedMessage(f"truncated: {len(self.data)} bytes, {end} needed")
        values = struct.unpack_from(f"{self.order}{count}{code}", self.data, self.pos)
        self.pos = end
        return values

    def int32(self) -> int:
        return self._take("i", 4)[0]

    def uint32(self) -> int:
        return self._take("I", 4)[0]

    def float64(self) -> float:
        return self._take("d", 8)[0]

    def string(self) -> str:
        length = self.uint32()
        end = self.pos + length
        if length == 0 or end > len(self.data):
            raise MalformedMessage(f"string of length {length} at byte {self.pos} does not fit the "
                                   f"{len(self.data)} bytes")
        if self.data[end - 1] != 0:
            raise MalformedMessage(f"string at byte {self.pos} is not NUL-terminated")
        raw = bytes(self.data[self.pos:end - 1])
        self.pos = end
        try:
            return raw.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise MalformedMessage(f"string is not UTF-8: {exc}") from None

    def count(self, min_element_size: int) -> int:
        """A sequence length, checked against the bytes left (no huge allocation on a bad count)."""
        n = self.uint32()
        if n * min_element_size > len(self.data) - self.pos:
            raise MalformedMessage(f"sequence of {n} elements does not fit the {len(self.data)} bytes")
        return n

    def doubles(self) -> tuple[float, ...]:
        n = self.count(8)
        return self._take("d", 8, n) if n else ()


def decode_joint_state(data: bytes) -> JointStateView:
    """sensor_msgs/JointState from its CDR bytes (:class:`MalformedMessage` if they are not one)."""
    r = _Reader(data)
    sec = r.int32()
    nanosec = r.uint32()
    frame_id = r.string()
    name = tuple(r.string() for _ in range(r.count(5)))     # a name takes >= 5 bytes (length, NUL)
    return JointStateView(sec, nanosec, frame_id, name, r.doubles(), r.doubles(), r.doubles())


def decode_float64(data: bytes) -> float:
    """std_msgs/Float64's ``data`` from its CDR bytes (:class:`MalformedMessage` if they are not one)."""
    return _Reader(data).float64()


# -- encoding ------------------------------------------------------------------------------
def _joint_state_struct(frame_id: bytes, names: Sequence[bytes], sizes: Sequence[int]) -> struct.Struct:
    """The struct layout of a JointState with these strings and array sizes.

    Its arguments, in order: the encapsulation header, sec, nanosec, the frame_id's length and
    bytes, the name count, each name's length and bytes, then per array its count and values
    (see :func:`_string_args`)."""
    fmt = ["<4s"]
    pos = 0

    def put(code: str, size: int, align: int) -> None:
        nonlocal pos
        pad = -pos % align
        if pad:
            fmt.append(f"{pad}x")
        fmt.append(code)
        pos += pad + size

    def string(raw: bytes) -> None:
        put("I", 4, 4)
        put(f"{len(raw) + 1}s", len(raw) + 1, 1)        # struct pads the NUL

    put("iI", 8, 4)                                     # stamp
    string(frame_id)
    put("I", 4, 4)
    for raw in names:
        string(raw)
    for size in sizes:
        put("I", 4, 4)
        if size:
            put(f"{size}d", 8 * size, 8)
    return struct.Struct("".join(fmt))


def _encoded(text: str) -> bytes:
    """A ROS string's bytes (UTF-8, no NUL: a C string on the other side would end there)."""
    raw = text.encode("utf-8")
    if b"\0" in raw:
        raise ValueError(f"a ROS string cannot contain NUL: {text!r}")
    return raw


def _string_args(frame_id: bytes, names: Sequence[bytes]) -> list:
    args: list = [len(frame_id) + 1, frame_id, len(names)]
    for raw in names:
        args += (len(raw) + 1, raw)
    return args


def _pack(packer: struct.Struct, args: list) -> bytes:
    try:
        return packer.pack(*args)
    except struct.error as exc:          # a value that is not a number, a stamp out of range
        raise ValueError(f"cannot encode JointState: {exc}") from None


class JointStateCodec:
    """Encodes, and decodes fast, the JointState messages of one joint list with one value per
    joint in ``fields`` (the other arrays empty, the sensor_msgs convention).

    The struct layout is computed once per frame_id, so :meth:`pack` is one ``Struct.pack``;
    :meth:`unpack` reads a message of exactly that layout (little-endian, empty frame_id) with
    one ``Struct.unpack_from`` and anything else with :func:`decode_joint_state`. Bytes after
    the message's end are ignored, as CDR decoders do (serialized buffers may be padded).
    """

    def __init__(self, joints: Sequence[str], fields: Sequence[str]):
        unknown = set(fields) - set(ARRAYS)
        if unknown:
            raise ValueError(f"unknown JointState arrays {sorted(unknown)}; choose from {ARRAYS}")
        self.joints = tuple(joints)
        self.fields = tuple(f for f in ARRAYS if f in fields)
        self._names = [_encoded(j) for j in self.joints]
        n = len(self.joints)
        self._sizes = [n if f in self.fields else 0 for f in ARRAYS]
        self._layouts: dict[str, tuple[struct.Struct, list]] = {}
        # The fast path of unpack: the empty-frame_id layout unpacks to (header, sec, nanosec,
        # the string fields as below, then per array its count and values).
        self._fast, strings = self._layout("")
        # unpacked, the strings come back with their NUL (the lengths and counts as packed)
        self._strings = tuple(raw + b"\0" if isinstance(raw, bytes) else raw for raw in strings)
        self._arrays_at = 3 + len(self._strings)

    def _layout(self, frame_id: str) -> tuple[struct.Struct, list]:
        layout = self._layouts.get(frame_id)
        if layout is None:
            raw = _encoded(frame_id)
            layout = (_joint_state_struct(raw, self._names, self._sizes), _string_args(raw, self._names))
            if len(self._layouts) >= _MAX_FRAME_ID_LAYOUTS:
                self._layouts.clear()
            self._layouts[frame_id] = layout
        return layout

    def pack(self, sec: int, nanosec: int, frame_id: str, values: Sequence[float]) -> bytes:
        """The CDR bytes of the message: this stamp and frame_id, and ``values`` array by array
        (in position, velocity, effort order), joint by joint within an array."""
        packer, strings = self._layout(frame_id)
        n = len(self.joints)
        if len(values) != n * len(self.fields):
            raise ValueError(f"{len(values)} values for {n} joint(s) x {len(self.fields)} array(s)")
        args = [ENCAPSULATION_LE, sec, nanosec, *strings]
        i = 0
        for size in self._sizes:
            args.append(size)
            if size:
                args += values[i:i + size]
                i += size
        return _pack(packer, args)

    def unpack(self, data: bytes) -> JointStateView:
        """The decoded message (:class:`MalformedMessage` if ``data`` is not a JointState)."""
        if len(data) >= self._fast.size:
            fields = self._fast.unpack_from(data)
            i = self._arrays_at
            if fields[0] == ENCAPSULATION_LE and fields[3:i] == self._strings:
                arrays = []
                for size in self._sizes:
                    if fields[i] != size:
                        break
                    arrays.append(fields[i + 1:i + 1 + size])
                    i += 1 + size
                else:
                    return JointStateView(fields[1], fields[2], "", self.joints, *arrays)
        return decode_joint_state(data)


def encode_joint_state(sec: int, nanosec: int, frame_id: str, name: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    """The CDR bytes of any JointState (arrays of any sizes; slower than a :class:`JointStateCodec`)."""
    raw_names = [_encoded(n) for n in name]
    raw_frame = _encoded(frame_id)
    arrays = (list(position), list(velocity), list(effort))
    args = [ENCAPSULATION_LE, sec, nanosec, *_string_args(raw_frame, raw_names)]
    for values in arrays:
        args.append(len(values))
        args += values
    return _pack(_joint_state_struct(raw_frame, raw_names, [len(a) for a in arrays]), args)


def encode_float64(value: float) -> bytes:
    """The CDR bytes of std_msgs/Float64 ``value``."""
    return _FLOAT64.pack(ENCAPSULATION_LE, value)


def encode_clock(sec: int, nanosec: int) -> bytes:
    """The CDR bytes of rosgraph_msgs/Clock at ``sec``, ``nanosec``."""
    return _CLOCK.pack(ENCAPSULATION_LE, sec, nanosec)


class LabelledArrayCodec:
    """std_msgs/Float64MultiArray in the labelled layout of :func:`.interfaces.labelled_layout`:
    one dimension whose label lists the ``fields``, size = stride = their number, data_offset 0,
    and one value per field. :meth:`pack` and :meth:`unpack` are one ``Struct`` call each."""

    def __init__(self, fields: Sequence[str]):
        self.fields = tuple(fields)
        label = _encoded(",".join(self.fields))
        n = len(self.fields)
        # header | dim count | label length, label, NUL | size, stride | data_offset | data count | data
        head = f"<4sII{len(label) + 1}s"
        pad = -(4 + 4 + len(label) + 1) % 4
        fmt = head + (f"{pad}x" if pad else "") + "IIII"
        pos = 8 + len(label) + 1 + pad + 16                  # payload bytes so far
        pad8 = -pos % 8
        self._struct = struct.Struct(fmt + (f"{pad8}x" if pad8 else "") + f"{n}d")
        # (header, one dim, label length, label, size, stride, data_offset, data count); unpacked,
        # the label comes back with its NUL
        self._prefix = (ENCAPSULATION_LE, 1, len(label) + 1, label, n, n, 0, n)
        self._expected = self._prefix[:3] + (label + b"\0",) + self._prefix[4:]

    def pack(self, values: Sequence[float]) -> bytes:
        """The CDR bytes of the message holding ``values`` (one per field, in order)."""
        if len(values) != len(self.fields):
            raise ValueError(f"{len(values)} values for {len(self.fields)} fields")
        try:
            return self._struct.pack(*self._prefix, *values)
        except struct.error as exc:
            raise ValueError(f"cannot encode Float64MultiArray: {exc}") from None

    def unpack(self, data: bytes) -> tuple[float, ...]:
        """The values of a message in this layout (:class:`MalformedMessage` for anything else,
        including a well-formed Float64MultiArray with another label)."""
        if len(data) < self._struct.size:
            raise MalformedMessage(f"{len(data)} bytes: too short for the {len(self.fields)}-field layout")
        fields = self._struct.unpack_from(data)
        head = len(self._expected)
        if fields[:head] != self._expected:
            raise MalformedMessage("not a Float64MultiArray in the layout of "
                                   f"{','.join(self.fields[:3])},...")
        return fields[head:]
