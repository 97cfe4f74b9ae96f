"""circhyd_ros.ros.cdr against rclpy's own serializer: what one writes the other must read.

Messages are compared decoded, never as bytes (rclpy leaves garbage in padding bytes)."""
from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from builtin_interfaces.msg import Time
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from circhyd_ros.ros import cdr
from circhyd_ros.ros import interfaces as names

JOINT = "hip_joint"
floats = st.floats(allow_nan=False, allow_infinity=True, width=64)
texts = st.text(st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"), max_size=12)   # ROS strings hold no NUL


def view_of(msg: JointState) -> cdr.JointStateView:
    return cdr.JointStateView(msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id, tuple(msg.name),
                              tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))


@st.composite
def joint_states(draw) -> JointState:
    names = draw(st.lists(texts, max_size=4))
    msg = JointState(name=names)
    for field in cdr.ARRAYS:                 # each array empty or one value per name (or any size)
        size = draw(st.sampled_from([0, len(names), draw(st.integers(0, 5))]))
        setattr(msg, field, draw(st.lists(floats, min_size=size, max_size=size)))
    msg.header.stamp.sec = draw(st.integers(-2 ** 31, 2 ** 31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 2 ** 32 - 1))
    msg.header.frame_id = draw(texts)
    return msg


@settings(max_examples=300, deadline=None)
@given(msg=joint_states())
def test_decode_reads_what_rclpy_writes_and_rclpy_reads_what_encode_writes(msg):
    assert cdr.decode_joint_state(serialize_message(msg)) == view_of(msg)
    h = msg.header
    data = cdr.encode_joint_state(h.stamp.sec, h.stamp.nanosec, h.frame_id, msg.name, msg.position, msg.velocity,
                                  msg.effort)
    assert deserialize_message(data, JointState) == msg


@pytest.mark.parametrize("fields", [("position",), ("position", "velocity", "effort"), ("velocity",), ()])
@pytest.mark.parametrize("frame_id", ["", "a", "base", "hip_link_7"])
@pytest.mark.parametrize("joints", [[JOINT], ["j"], [JOINT, "knee_joint"]])
def test_codec_round_trips_through_rclpy_on_its_fast_path_and_off_it(fields, frame_id, joints):
    codec = cdr.JointStateCodec(joints, fields)
    values = [0.25 * (i + 1) * (-1) ** i for i in range(len(joints) * len(fields))]
    data = codec.pack(12, 345_678_901, frame_id, values)
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id, list(msg.name)) == (
        12, 345_678_901, frame_id, joints)
    per_field = {f: values[i * len(joints):(i + 1) * len(joints)] for i, f in enumerate(codec.fields)}
    for field in cdr.ARRAYS:
        assert list(getattr(msg, field)) == per_field.get(field, [])
    assert codec.unpack(data) == codec.unpack(serialize_message(msg)) == view_of(msg)


def test_codec_fast_path_falls_back_for_other_messages_of_the_same_size():
    """(rclpy's serialized buffers may carry trailing bytes beyond the message: both paths ignore them.)"""
    codec = cdr.JointStateCodec([JOINT], ("position",))
    same_size = JointState(name=["hip_jOint"], position=[1.0])          # another joint, same layout
    others = [same_size, JointState(name=[JOINT], velocity=[1.0]), JointState(name=[JOINT], position=[1.0, 2.0]),
              JointState(name=[JOINT, "knee"], position=[1.0])]
    for msg in others:
        assert codec.unpack(serialize_message(msg)) == view_of(msg)


def test_big_endian_payloads_are_decoded():
    msg = JointState(name=[JOINT], position=[0.5], velocity=[], effort=[-2.0, 3.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = -7, 9, "f"
    name = JOINT.encode() + b"\0"
    body = (struct.pack(">iI", -7, 9) + struct.pack(">I", 2) + b"f\0" + b"\0\0"
            + struct.pack(">I", 1) + struct.pack(">I", len(name)) + name + b"\0\0"
            + struct.pack(">I", 1) + struct.pack(">d", 0.5)           # at payload offset 40: aligned
            + struct.pack(">I", 0) + struct.pack(">I", 2) + struct.pack(">2d", -2.0, 3.0))
    assert cdr.decode_joint_state(b"\x00\x00\x00\x00" + body) == view_of(msg)


def test_every_truncation_and_corruption_is_a_malformed_message():
    data = cdr.encode_joint_state(1, 2, "base", [JOINT, "knee"], [0.1, 0.2], [0.3, 0.4])   # no trailing bytes
    assert cdr.decode_joint_state(data).velocity == (0.3, 0.4)
    for n in range(len(data)):
        with pytest.raises(cdr.MalformedMessage):
            cdr.decode_joint_state(data[:n])
    codec = cdr.JointStateCodec([JOINT], cdr.ARRAYS)
    good = codec.pack(1, 2, "", [0.1, 0.2, 0.3])
    # where things are: the name count at byte 20, the name's length at 24, the name at 28,
    # the position count at 40 (after padding)
    assert struct.unpack_from("<3I", good, 16)[1:] == (1, len(JOINT) + 1) and good[28:37] == JOINT.encode()
    assert struct.unpack_from("<I", good, 40)[0] == 1
    bad = {
        "encapsulation": b"\x00\x07" + good[2:],
        "pl_cdr": b"\x00\x03" + good[2:],
        "no NUL": good[:37] + b"x" + good[38:],
        "not UTF-8": good[:28] + b"\xff" + good[29:],
        "name count": good[:20] + struct.pack("<I", 2 ** 30) + good[24:],
        "name length": good[:24] + struct.pack("<I", 200) + good[28:],
        "string length": good[:12] + struct.pack("<I", 2 ** 31) + good[16:],
        "zero length string": good[:12] + struct.pack("<I", 0) + good[16:],
        "array count": good[:40] + struct.pack("<I", 2 ** 31) + good[44:],
    }
    for what, data in bad.items():
        with pytest.raises(cdr.MalformedMessage):
            codec.unpack(data)
    for data in (b"", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\0" * 7, b"\x01\x01\x00\x00" + b"\0" * 8):
        with pytest.raises(cdr.MalformedMessage):
            cdr.decode_float64(data)


@settings(max_examples=400, deadline=None)
@given(data=st.binary(max_size=120))
def test_arbitrary_bytes_decode_or_raise_malformed_message_only(data):
    for decode in (cdr.decode_joint_state, cdr.JointStateCodec([JOINT], ("position",)).unpack, cdr.decode_float64):
        try:
            decode(data)
        except cdr.MalformedMessage:
            pass


@given(value=st.floats(width=64))
def test_float64_both_ways(value):
    back = deserialize_message(cdr.encode_float64(value), Float64).data
    assert back == value or (math.isnan(back) and math.isnan(value))
    got = cdr.decode_float64(serialize_message(Float64(data=value)))
    assert got == value or (math.isnan(got) and math.isnan(value))


def test_encoders_reject_values_they_cannot_encode_with_a_value_error():
    codec = cdr.JointStateCodec([JOINT], ("position",))
    with pytest.raises(ValueError, match="1 joint"):
        codec.pack(0, 0, "", [0.1, 0.2])
    with pytest.raises(ValueError, match="cannot encode"):
        codec.pack(2 ** 40, 0, "", [0.1])
    with pytest.raises(ValueError, match="NUL"):
        codec.pack(0, 0, "a\0b", [0.1])
    with pytest.raises(ValueError, match="unknown JointState arrays"):
        cdr.JointStateCodec([JOINT], ("torque",))


@pytest.mark.parametrize("fields", [("a",), ("ab", "c"), ("abc", "de", "f"), names.GROUND_TRUTH_FIELDS,
                                    names.DIAGNOSTIC_FIELDS])
def test_labelled_arrays_both_ways_through_rclpy(fields):
    codec = cdr.LabelledArrayCodec(fields)
    values = [0.5 * i - 1.0 for i in range(len(fields))]
    assert deserialize_message(codec.pack(values), Float64MultiArray) == names.fill(names.labelled_message(fields),
                                                                                    values)
    assert codec.unpack(serialize_message(names.fill(names.labelled_message(fields), values))) == tuple(values)


def test_labelled_arrays_of_another_layout_or_cut_short_are_malformed():
    codec = cdr.LabelledArrayCodec(names.GROUND_TRUTH_FIELDS)
    other = names.fill(names.labelled_message(names.DIAGNOSTIC_FIELDS), [0.0] * len(names.DIAGNOSTIC_FIELDS))
    relabelled = names.fill(names.labelled_message(["x"] * len(names.GROUND_TRUTH_FIELDS)),
                            [0.0] * len(names.GROUND_TRUTH_FIELDS))
    good = codec.pack([1.0] * len(names.GROUND_TRUTH_FIELDS))
    for data in (serialize_message(other), serialize_message(relabelled), good[:-1], b"", b"\x00\x01\x00\x00"):
        with pytest.raises(cdr.MalformedMessage):
            codec.unpack(data)
    with pytest.raises(ValueError, match="fields"):
        codec.pack([1.0])


def test_clock_is_what_rclpy_reads():
    assert deserialize_message(cdr.encode_clock(12, 345), Clock) == Clock(clock=Time(sec=12, nanosec=345))
