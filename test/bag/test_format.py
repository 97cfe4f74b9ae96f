"""The MCAP layout rosbag2 writes, checked without a ROS graph: schemas, QoS YAML, bag metadata,
round trips through two independent readers, damaged files, write errors."""
from __future__ import annotations

import errno
import struct

import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2._dynamic import generate_dynamic
from rclpy.serialization import serialize_message

from circhyd_ros.bag import metadata as bag_info
from circhyd_ros.bag import qos as qos_yaml
from circhyd_ros.bag import schema
from circhyd_ros.bag.reader import BagFormatError, BagNotFoundError, BagReader
from circhyd_ros.bag.writer import BagWriteError, McapBagWriter, ThreadedBagWriter
from circhyd_ros.bag.yaml_emit import dump

from .conftest import plain_equal, read_with_mcap, read_with_rclpy, to_plain

GRAPH_TYPES = ("sensor_msgs/msg/JointState", "std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray",
               "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock", "rcl_interfaces/msg/ParameterEvent",
               "rcl_interfaces/msg/Log")
DOC_QOS_KEYS = set(qos_yaml.KEYS)


def _summary(path):
    with open(path, "rb") as f:
        return make_reader(f).get_summary()


# -- schemas ---------------------------------------------------------------------------------
def test_schema_text_layout_matches_rosbag2(rosbag2_bag, monkeypatch):
    """Fed the .msg texts rosbag2 saw (split out of its own file), the builder gives its schema byte for byte."""
    summary = _summary(rosbag2_bag)
    texts = {}
    for s in summary.schemas.values():
        parts = s.data.decode().split("\n" + schema.SEPARATOR)
        pkg, _, name = s.name.split("/")
        texts[f"{pkg}/{name}"] = parts[0]
        for part in parts[1:]:
            head, _, body = part.partition("\n")
            assert head.startswith("MSG: ")
            texts[head[5:]] = body

    def fake_read(type_name, extension):
        pkg, _, name = schema.split_type(type_name)
        if extension != ".msg" or f"{pkg}/{name}" not in texts:
            raise schema.DefinitionNotFoundError(type_name)
        return texts[f"{pkg}/{name}"], pkg

    monkeypatch.setattr(schema, "_read_definition", fake_read)
    schema.message_definition.cache_clear()
    try:
        for s in summary.schemas.values():
            assert schema.message_definition(s.name) == (s.encoding, s.data.decode()), s.name
    finally:
        schema.message_definition.cache_clear()


@pytest.mark.parametrize("type_name", GRAPH_TYPES)
def test_installed_schema_texts_parse_and_hash(type_name):
    encoding, text = schema.message_definition(type_name)
    assert encoding == "ros2msg"
    pkg, _, name = type_name.split("/")
    msg_file = schema.share_directory(pkg) / "msg" / f"{name}.msg"
    assert text.startswith(msg_file.read_text())
    for block in text.split("\n" + schema.SEPARATOR)[1:]:
        assert block.startswith("MSG: ") and "/msg/" not in block.splitlines()[0]
    assert type_name in generate_dynamic(type_name, text)           # mcap_ros2 parses it
    assert schema.type_hash(type_name).startswith("RIHS01_") and len(schema.type_hash(type_name)) == 71


def test_type_hashes_equal_rosbag2s(rosbag2_bag):
    summary = _summary(rosbag2_bag)
    for ch in summary.channels.values():
        name = summary.schemas[ch.schema_id].name
        if name.startswith("rcl_interfaces/"):
            assert schema.type_hash(name) == ch.metadata["topic_type_hash"]


def test_missing_definition_is_rosbag2s_unknown(tmp_path):
    with McapBagWriter(tmp_path / "u.mcap") as w:
        w.add_topic("/x", "no_such_pkg/msg/Thing")
    s = _summary(tmp_path / "u.mcap")
    (sch,) = s.schemas.values()
    assert (sch.name, sch.encoding, sch.data) == ("no_such_pkg/msg/Thing", "unknown", b"")


# -- QoS -------------------------------------------------------------------------------------
def test_qos_integer_form_reads_and_layout_is_yaml_cpp(rosbag2_bag):
    summary = _summary(rosbag2_bag)
    for ch in summary.channels.values():
        text = ch.metadata["offered_qos_profiles"]
        raw = yaml.safe_load(text)
        assert dump(raw) == text                          # our emitter lays out YAML as yaml-cpp does
        profiles = qos_yaml.load_profiles(text)
        assert profiles and all(set(p) == DOC_QOS_KEYS for p in profiles)
        assert profiles[0]["reliability"] == "reliable" and profiles[0]["history"] == "unknown"
    rosout = next(c for c in summary.channels.values() if c.topic == "/rosout")
    p = qos_yaml.load_profiles(rosout.metadata["offered_qos_profiles"])[0]
    assert p["durability"] == "transient_local" and p["lifespan"] == {"sec": 10, "nsec": 0}


def test_qos_jazzy_string_form_round_trip():
    from rclpy.duration import Duration
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    q = QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.TRANSIENT_LOCAL,
                   lifespan=Duration(seconds=2, nanoseconds=5))
    profile = qos_yaml.from_rclpy(q)
    text = qos_yaml.dump_profiles([profile])
    assert text.splitlines()[:4] == ["- history: keep_last", "  depth: 7", "  reliability: best_effort",
                                     "  durability: transient_local"]
    assert "  lifespan:\n    sec: 2\n    nsec: 5" in text
    assert set(yaml.safe_load(text)[0]) == DOC_QOS_KEYS
    back = qos_yaml.to_rclpy(qos_yaml.load_profiles(text)[0])
    assert (back.depth, back.reliability, back.durability, back.lifespan.nanoseconds) == (
        7, ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL, 2_000_000_005)
    infinite = qos_yaml.from_rclpy(QoSProfile(depth=1))["deadline"]
    assert infinite in ({"sec": 9223372036, "nsec": 854775807}, {"sec": 0, "nsec": 0})
    with pytest.raises(qos_yaml.QosFormatError, match="misses"):
        qos_yaml.load_profiles("- history: keep_last\n")


# -- writer / readers ------------------------------------------------------------------------
def _graph_messages(n):
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

    for i in range(n):
        stamp = Time(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)
        yield "/ns/measured_joint_states", JointState(header=Header(stamp=stamp), name=["hip"], position=[0.001 * i])
        yield "/ns/joint_states", JointState(name=["hip"], position=[i * 1e-3], velocity=[-0.5], effort=[float("nan")])
        yield "/ns/valve_command", Float64(data=(-1.0) ** i * i / 7.0)
        yield "/ns/controller/diagnostics", Float64MultiArray(
            layout=MultiArrayLayout(dim=[MultiArrayDimension(label="a,b,c", size=3, stride=3)]), data=[1.0, 2.5, i])
        yield "/clock", Clock(clock=stamp)
        if i % 100 == 0:
            yield "/ns/diagnostics", DiagnosticArray(header=Header(stamp=stamp, frame_id="base"), status=[DiagnosticStatus(
                level=b"\x01", name="loop", message="ok", hardware_id="sim",
                values=[KeyValue(key="late", value=str(i))])])


def _write(path, n=300, **kw):
    published = []
    writer = ThreadedBagWriter(path, **kw).open()
    ids = {}
    t = 1_700_000_000_000_000_000
    for k, (topic, msg) in enumerate(_graph_messages(n)):
        type_name = type(msg).__module__.split(".")[0] + "/msg/" + type(msg).__name__
        if topic not in ids:
            ids[topic] = writer.add_topic(topic, type_name, [qos_yaml.default_profile()])
        assert writer.write(ids[topic], serialize_message(msg), t + k * 1000, t + k * 1000 - 7)
        published.append((topic, t + k * 1000, t + k * 1000 - 7, msg))
    return writer.close(), published


@pytest.mark.parametrize("compression", ["none", "zstd", "lz4"])
def test_round_trip_two_independent_readers(tmp_path, compression):
    path = tmp_path / "run.mcap"
    summary, published = _write(path, 300, compression=compression, chunk_size=16 * 1024)
    assert summary.complete and summary.message_count == len(published) and summary.dropped == 0
    via_mcap = read_with_mcap(path)
    via_rclpy = read_with_rclpy(path)
    assert len(via_mcap) == len(via_rclpy) == len(published)
    for (t, lt, pt, msg), a, b in zip(published, via_mcap, via_rclpy):
        assert a[:3] == b[:3] == (t, lt, pt)
        expected = to_plain(msg)
        assert plain_equal(to_plain(b[3]), expected)
        assert plain_equal(to_plain(a[3]), expected), (t, to_plain(a[3]), expected)
    s = _summary(path)
    assert s.statistics.message_count == len(published) and s.statistics.chunk_count > 1
    assert all(ci.message_index_offsets for ci in s.chunk_indexes)
    assert {ci.compression for ci in s.chunk_indexes} == {"" if compression == "none" else compression}
    for sch in s.schemas.values():
        assert sch.encoding == "ros2msg" and sch.name.count("/") == 2
        generate_dynamic(sch.name, sch.data.decode())
    for ch in s.channels.values():
        assert ch.message_encoding == "cdr" and ch.metadata["topic_type_hash"].startswith("RIHS01_")
        assert set(yaml.safe_load(ch.metadata["offered_qos_profiles"])[0]) == DOC_QOS_KEYS
    with open(path, "rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        records = [m for m in r.iter_metadata() if m.name == "rosbag2"]
    assert len(records) == 2                              # at open (empty) and at close, as rosbag2
    first = bag_info.parse(records[0].metadata["serialized_metadata"])
    assert first["message_count"] == 0 and first["starting_time"]["nanoseconds_since_epoch"] == bag_info.NO_START
    info = bag_info.parse(records[-1].metadata["serialized_metadata"])
    raw = yaml.safe_load(records[-1].metadata["serialized_metadata"])
    assert list(raw) == list(bag_info.KEYS)
    assert (raw["version"], raw["storage_identifier"], raw["ros_distro"]) == (9, "mcap", "jazzy")
    assert raw["message_count"] == len(published)
    assert raw["starting_time"]["nanoseconds_since_epoch"] == published[0][1]
    assert raw["duration"]["nanoseconds"] == published[-1][1] - published[0][1]
    assert raw["relative_file_paths"] == ["run.mcap"] and raw["files"][0]["message_count"] == len(published)
    counts = {e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]}
    assert counts == {t: sum(1 for p in published if p[0] == t) for t in counts}
    for e in raw["topics_with_message_count"]:
        assert set(e["topic_metadata"]) == set(bag_info.TOPIC_KEYS)
        assert set(e["topic_metadata"]["offered_qos_profiles"][0]) == DOC_QOS_KEYS


def test_reader_reads_rosbag2s_file(rosbag2_bag):
    r = BagReader(rosbag2_bag)
    assert r.profile == "ros2" and r.report.complete
    assert {c.topic: c.type for c in r.channels.values()} == {
        "/rosout": "rcl_interfaces/msg/Log", "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
        "/events/write_split": "rosbag2_interfaces/msg/WriteSplitEvent"}
    assert r.message_counts() == {"/rosout": 0, "/parameter_events": 7, "/events/write_split": 0}
    info = r.rosbag2_metadata
    assert info["version"] == 8 and info["message_count"] == 7
    assert all(set(p) == DOC_QOS_KEYS for e in info["topics_with_message_count"]
               for p in e["topic_metadata"]["offered_qos_profiles"])
    assert [m[3] for m in read_with_mcap(rosbag2_bag)] and len(read_with_rclpy(rosbag2_bag)) == 7


def test_truncated_file_reads_complete_chunks(tmp_path):
    path = tmp_path / "run.mcap"
    _, published = _write(path, 400, chunk_size=8 * 1024)
    data = path.read_bytes()
    chunks = _summary(path).chunk_indexes
    for cut in (chunks[3].chunk_start_offset + 100, chunks[-1].chunk_start_offset + chunks[-1].chunk_length + 20,
                len(data) - 5):
        part = tmp_path / f"cut_{cut}.mcap"
        part.write_bytes(data[:cut])
        r = BagReader(part)
        got = list(r.messages())
        whole = [c for c in chunks if c.chunk_start_offset + c.chunk_length <= cut]
        assert not r.report.complete and r.report.stopped_at is not None and r.report.stopped_at <= cut
        assert "stopped at byte" in r.report.describe()
        # every message of every complete chunk, in order, and nothing else
        assert [(m.topic, m.log_time) for m in got] == [(p[0], p[1]) for p in published[:len(got)]]
        in_whole = sum(1 for p in published if whole and p[1] <= whole[-1].message_end_time)
        assert len(got) == in_whole


def test_corrupt_chunk_is_skipped_and_reading_goes_on(tmp_path):
    path = tmp_path / "run.mcap"
    _, published = _write(path, 200, chunk_size=8 * 1024)
    chunks = _summary(path).chunk_indexes
    data = bytearray(path.read_bytes())
    bad = chunks[1]
    data[bad.chunk_start_offset + bad.chunk_length - 30] ^= 0xFF     # inside the records of chunk 1
    path.write_bytes(bytes(data))
    r = BagReader(path)
    got = list(r.messages())
    assert r.report.complete and len(r.report.skipped_chunks) == 1
    skipped = r.report.skipped_chunks[0]
    assert (skipped.index, skipped.offset, skipped.length) == (1, bad.chunk_start_offset, bad.chunk_length)
    assert f"chunk 1 at bytes {bad.chunk_start_offset}..{bad.chunk_start_offset + bad.chunk_length - 1}" in \
        r.report.describe()
    assert "CRC" in r.report.describe()
    assert 0 < len(got) < len(published)


def test_missing_and_non_mcap_files(tmp_path):
    with pytest.raises(BagNotFoundError, match="does not exist"):
        BagReader(tmp_path / "nope.mcap")
    (tmp_path / "x.mcap").write_bytes(b"not an mcap file at all")
    with pytest.raises(BagFormatError, match="not an MCAP file"):
        BagReader(tmp_path / "x.mcap")


def test_unwritable_path_and_full_disk(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(BagWriteError, match=r"cannot create recording .*file/run.mcap: .*"):
        McapBagWriter(tmp_path / "file" / "run.mcap").open()
    with pytest.raises(BagWriteError, match="disk full"):
        McapBagWriter("/dev/full").open()
    (tmp_path / "exists.mcap").write_bytes(b"")
    with pytest.raises(BagWriteError, match="exists"):
        McapBagWriter(tmp_path / "exists.mcap", overwrite=False).open()


def test_disk_full_during_recording_is_reported(tmp_path, monkeypatch):
    from circhyd_ros.bag import writer as writer_mod

    w = ThreadedBagWriter(tmp_path / "run.mcap", chunk_size=4096).open()
    real = writer_mod._DirectFile.write

    def failing(self, data):
        if self.pos > 20_000:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, data)

    monkeypatch.setattr(writer_mod._DirectFile, "write", failing)
    cid = w.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(5000):
        w.write(cid, b"\x00\x01\x00\x00" + struct.pack("<d", i), i + 1)
    with pytest.raises(BagWriteError, match="disk full"):
        w.close()
    assert w.error is not None
