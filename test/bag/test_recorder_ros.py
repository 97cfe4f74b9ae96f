"""The ``recorder`` node and the Recorder class on a live graph; the ``replay`` node.

The recorder runs as its own process (the real executable, ``python -m``), a publisher in this
process sends the graph's message types at 1 kHz; the recording is read back with both
independent readers and compared field by field with what was published.
"""
from __future__ import annotations

import signal
import subprocess
import time

import pytest
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterEvent
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

from circhyd_ros.bag import qos as qos_yaml
from circhyd_ros.bag.reader import BagReader
from circhyd_ros.ros.recorder_node import graph_topics, run_recorder
from circhyd_ros.ros.replay_node import ReplayNode

from .conftest import PYTHON, plain_equal, python_env, read_with_mcap, read_with_rclpy, to_plain

pytestmark = pytest.mark.ros

RATE_HZ = 1000
QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)   # the graph's LOOP_QOS


def _publishers(node):
    return {
        "measured_joint_states": node.create_publisher(JointState, "measured_joint_states", QOS),
        "valve_command": node.create_publisher(Float64, "valve_command", QOS),
        "controller/diagnostics": node.create_publisher(Float64MultiArray, "controller/diagnostics", QOS),
        "/diagnostics": node.create_publisher(DiagnosticArray, "/diagnostics", QOS),   # absolute, as the nodes
        "/clock": node.create_publisher(Clock, "/clock", QoSProfile(depth=1)),
    }


def _message(topic, i):
    stamp = Time(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)
    if topic == "measured_joint_states":
        return JointState(header=Header(stamp=stamp), name=["hip"], position=[i * 1e-4])
    if topic == "valve_command":
        return Float64(data=(-1.0) ** i * i / 3.0)
    if topic == "controller/diagnostics":
        return Float64MultiArray(layout=MultiArrayLayout(dim=[MultiArrayDimension(label="u,e", size=2, stride=2)]),
                                 data=[i * 0.5, -i * 0.25])
    if topic == "/diagnostics":
        return DiagnosticArray(header=Header(stamp=stamp), status=[DiagnosticStatus(
            name="loop", message="ok", values=[KeyValue(key="k", value=str(i))])])
    return Clock(clock=stamp)


def _start_recorder(path, namespace, *extra):
    cmd = [PYTHON, "-m", "circhyd_ros.ros.recorder_node", "--ros-args", "-p", f"path:={path}",
           "-p", f"namespace:={namespace}", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=python_env())


def _wait_matched(h, pubs, proc, timeout=20.0):
    ok = h.spin_until(lambda: proc.poll() is not None or all(p.get_subscription_count() > 0 for p in pubs.values()),
                      timeout)
    assert proc.poll() is None, proc.communicate()[0]
    assert ok, "recorder did not subscribe to every topic"


def _stop(proc, sig):
    proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, out


def _publish_at_rate(h, pubs, n, on_tick=None):
    """n samples of every topic at RATE_HZ (a 1 kHz loop, as the plant's); what was published."""
    sent = {t: [] for t in pubs}
    t0 = time.monotonic()
    for i in range(n):
        for topic, pub in pubs.items():
            if topic == "/diagnostics" and i % 10:
                continue
            msg = _message(topic, i)
            pub.publish(msg)
            sent[topic].append(msg)
        if on_tick is not None:
            on_tick(i)
        delay = t0 + (i + 1) / RATE_HZ - time.monotonic()
        if delay > 0:
            time.sleep(delay)
    return sent, time.monotonic() - t0


def _full_name(h, topic):
    return topic if topic.startswith("/") else f"{h.namespace}/{topic}"


def test_recorder_node_1khz_counts_fields_and_sigint(h, tmp_path):
    pub_node = h.node("talker")
    pub_node.declare_parameter("gain", 1.0)
    pubs = _publishers(pub_node)
    path = tmp_path / "run.mcap"
    proc = _start_recorder(path, h.namespace)
    try:
        _wait_matched(h, pubs, proc)
        time.sleep(0.3)       # the recorder's /parameter_events subscription, made in the same pass
        sent, elapsed = _publish_at_rate(
            h, pubs, 2000, on_tick=lambda i: i == 1000 and pub_node.set_parameters([Parameter("gain", value=2.5)]))
        h.spin_until(lambda: False, 1.0)
        code, out = _stop(proc, signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert elapsed < 4.0, f"publisher too slow for 1 kHz ({elapsed:.2f} s for 2 s)"
    assert code == 0, out
    assert "Traceback" not in out and "closed" in out
    reader = BagReader(path)
    counts = reader.message_counts()
    assert reader.report.ok, reader.report.describe()
    for topic, msgs in sent.items():
        assert counts[_full_name(h, topic)] == len(msgs), (topic, counts)
    info = reader.rosbag2_metadata
    assert info["ros_distro"] == "jazzy" and info["version"] == 9
    meta_counts = {e["topic_metadata"]["name"]: e["message_count"] for e in info["topics_with_message_count"]}
    assert {k: v for k, v in meta_counts.items() if k != "/parameter_events"} == {
        k: v for k, v in counts.items() if k != "/parameter_events"}
    qos = {c.topic: c.offered_qos_profiles for c in reader.channels.values()}
    assert qos[_full_name(h, "valve_command")][0]["reliability"] == "reliable"
    # field by field, both readers, in publication order per topic
    for via in (read_with_mcap(path), read_with_rclpy(path)):
        by_topic = {}
        for topic, log_time, publish_time, msg in via:
            by_topic.setdefault(topic, []).append(msg)
            assert publish_time == log_time or publish_time > 0
        for topic, msgs in sent.items():
            got = by_topic[_full_name(h, topic)]
            assert all(plain_equal(to_plain(a), to_plain(b)) for a, b in zip(got, msgs)), topic
    events = [deserialize_message(m.data, ParameterEvent) for m in BagReader(path).messages("/parameter_events")]
    mine = [e for e in events if e.node == f"{h.namespace}/talker"]
    assert any(p.name == "gain" and p.value.double_value == 2.5 for e in mine for p in e.changed_parameters)


def test_recorder_node_sigterm_closes_the_file(h, tmp_path):
    pub_node = h.node("talker")
    pubs = {"valve_command": pub_node.create_publisher(Float64, "valve_command", QOS)}
    path = tmp_path / "term.mcap"
    proc = _start_recorder(path, h.namespace, "-p", "compression:=zstd")
    try:
        _wait_matched(h, pubs, proc)
        sent, _ = _publish_at_rate(h, pubs, 300)
        h.spin_until(lambda: False, 0.5)
        code, out = _stop(proc, signal.SIGTERM)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert code == 0 and "Traceback" not in out, out
    reader = BagReader(path)
    assert reader.message_counts()[_full_name(h, "valve_command")] == 300
    assert reader.report.ok and reader.rosbag2_metadata["message_count"] >= 300


def test_recorder_node_unwritable_path_is_one_clear_line(tmp_path):
    (tmp_path / "file").write_text("")
    proc = _start_recorder(tmp_path / "file" / "run.mcap", "/nowhere")
    code, out = proc.wait(30), proc.stdout.read()
    assert code == 1
    assert "cannot create recording" in out and "not a directory" in out and "Traceback" not in out


def test_recorder_class_for_the_graph_runner(h, tmp_path):
    talker = h.node("talker")
    pubs = _publishers(talker)
    rec = run_recorder(h.context, tmp_path, namespace=h.namespace, compression="lz4")
    h.adopt(rec.node)
    rec.start()
    wanted = [t for t in graph_topics(h.namespace, lockstep=True)
              if t.split("/")[-1] in ("measured_joint_states", "valve_command", "diagnostics", "clock")]
    assert h.spin_until(lambda: rec.connected(wanted), 10.0), rec.subscriptions.keys()
    for i in range(200):
        for topic, pub in pubs.items():
            pub.publish(_message(topic, i))
        h.executor.spin_once(timeout_sec=0.0)
    assert rec.drain(h.executor, quiet=0.2, timeout=5.0)
    summary = rec.close()
    assert summary.path == str(tmp_path / "run.mcap") and summary.dropped == 0
    for topic in pubs:
        assert summary.counts[_full_name(h, topic)] == 200
    assert BagReader(tmp_path / "run.mcap").report.ok


# -- replay ----------------------------------------------------------------------------------
def test_replay_of_rosbag2s_file_publishes_its_parameter_events(h, rosbag2_bag):
    replay = ReplayNode(context=h.context, namespace=h.namespace, parameter_overrides=[
        Parameter("path", value=str(rosbag2_bag)), Parameter("wait_for_subscribers", value=True),
        Parameter("topics", value=["/parameter_events", "/events/write_split"]), Parameter("rate", value=1.0)])
    h.adopt(replay)
    assert "/events/write_split" in replay.result.skipped
    assert "not installed" in replay.result.skipped["/events/write_split"]
    listener = h.node("listener")
    got = []
    listener.create_subscription(ParameterEvent, "/parameter_events", got.append, QoSProfile(depth=100), raw=True)
    result = replay.play(h.executor)
    h.spin_until(lambda: False, 0.3)
    expected = [m for m in BagReader(rosbag2_bag).messages("/parameter_events")]
    assert result.published["/parameter_events"] == 7 and result.report.complete
    # The file's messages, decoded, in order (the listener may also see live nodes' events).
    want = [to_plain(deserialize_message(m.data, ParameterEvent)) for m in expected]
    seen = [to_plain(deserialize_message(d, ParameterEvent)) for d in got]
    matched = [s for s in seen if any(plain_equal(s, w) for w in want)]
    assert len(matched) == 7 and all(plain_equal(a, b) for a, b in zip(matched, want))
    from mcap_ros2._dynamic import generate_dynamic
    ch = next(c for c in BagReader(rosbag2_bag).channels.values() if c.topic == "/parameter_events")
    dec = generate_dynamic(ch.type, ch.schema_text)[ch.type]
    assert all(plain_equal(to_plain(dec(m.data)), w) for m, w in zip(expected, want))


def test_replay_paces_by_log_time_and_stops_where_a_truncated_file_ends(h, tmp_path):
    """(allow_partial: a damaged file is refused without it, see test_damaged_files.py)"""
    from circhyd_ros.bag.writer import McapBagWriter
    from rclpy.serialization import serialize_message

    path = tmp_path / "paced.mcap"
    with McapBagWriter(path, chunk_size=2048) as w:
        cid = w.add_topic("/paced", "std_msgs/msg/Float64", [qos_yaml.default_profile()])
        for i in range(200):
            w.write(cid, serialize_message(Float64(data=float(i))), 1_000_000_000 + i * 2_000_000)   # 2 ms apart
    data = path.read_bytes()
    (tmp_path / "cut.mcap").write_bytes(data[: len(data) // 2])
    listener = h.node("listener")
    got = []
    listener.create_subscription(Float64, "/paced", lambda m: got.append(m.data), QoSProfile(depth=500))
    for name, rate, offset in (("paced.mcap", 2.0, 0.1), ("cut.mcap", 4.0, 0.0)):
        got.clear()
        replay = h.adopt(ReplayNode(context=h.context, namespace=h.namespace, node_name=f"replay_{rate:g}",
                                  parameter_overrides=[
                                      Parameter("path", value=str(tmp_path / name)), Parameter("rate", value=rate),
                                      Parameter("start_offset", value=offset),
                                      Parameter("wait_for_subscribers", value=True),
                                      Parameter("allow_partial", value=True)]))
        t0 = time.monotonic()
        result = replay.play(h.executor)
        took = time.monotonic() - t0
        h.spin_until(lambda: len(got) >= sum(result.published.values()), 2.0)
        if name == "paced.mcap":
            assert result.published["/paced"] == 150 and got == [float(i) for i in range(50, 200)]
            assert 0.149 * 2 / rate <= took < 0.3 / rate + 0.5        # 149 gaps of 2 ms at rate 2
            assert result.report.complete
        else:
            n = result.published["/paced"]
            assert 0 < n < 200 and got == [float(i) for i in range(n)]
            assert not result.report.complete and "stopped at byte" in result.report.describe()


def test_replay_missing_file_is_an_error():
    proc = subprocess.run([PYTHON, "-m", "circhyd_ros.ros.replay_node", "--ros-args", "-p",
                           "path:=/nonexistent/run.mcap"], capture_output=True, text=True, env=python_env(),
                          timeout=60)
    assert proc.returncode == 1
    assert "does not exist" in proc.stderr + proc.stdout and "Traceback" not in proc.stderr
