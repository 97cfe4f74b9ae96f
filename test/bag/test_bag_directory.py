"""Recordings as rosbag2 writes them: a bag directory (``metadata.yaml`` beside the ``.mcap``) that
the independent ``rosbags`` library opens, log_time on ``/clock`` in lock-step (``ros2 bag record
--use-sim-time``) and publish_time from the middleware's source timestamp, with either executor."""
from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from circhyd_ros.bag import metadata as bag_info
from circhyd_ros.bag.reader import BagReader
from circhyd_ros.bag.writer import McapBagWriter
from circhyd_ros.cli.run_experiment import main as run_experiment
from circhyd_ros.ros.recorder_node import Recorder, bag_file
from test.ros.conftest import RosHarness

pytestmark = pytest.mark.ros


def rosbags_counts(directory) -> dict[str, int]:
    """Messages per topic (those with any) as ``rosbags`` reads the bag directory (through its
    metadata.yaml), checked against the counts its metadata gives."""
    counts: dict[str, int] = {}
    with RosbagsReader(directory) as reader:
        for connection, _, _ in reader.messages():
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        assert {c.topic: c.msgcount for c in reader.connections if c.msgcount} == counts
    return counts


def nonzero(counts: dict[str, int]) -> dict[str, int]:
    return {topic: n for topic, n in counts.items() if n}


def test_lockstep_run_is_a_bag_directory_on_simulated_time(tmp_path):
    before = time.time_ns()
    assert run_experiment(["--engine", "ros", "--duration", "5", "--output", str(tmp_path), "--quiet"]) == 0
    after = time.time_ns()
    assert (tmp_path / "metadata.yaml").is_file()
    reader = BagReader(tmp_path / "run.mcap")
    ours = nonzero(reader.message_counts())
    assert reader.report.ok
    assert rosbags_counts(tmp_path) == ours
    info = bag_info.parse((tmp_path / "metadata.yaml").read_text())
    assert info["relative_file_paths"] == ["run.mcap"] and info["message_count"] == sum(ours.values())

    lag, log_times, publish_times = [], [], []
    for m in reader.messages("/joint_states"):
        stamp = deserialize_message(m.data, JointState).header.stamp
        lag.append(m.log_time - (stamp.sec * 1_000_000_000 + stamp.nanosec))
        log_times.append(m.log_time)
        publish_times.append(m.publish_time)
    assert len(lag) == 5000
    # 5 s of simulated time span 5 s of log_time (the last /clock, published every 10 ms, stamps it)
    assert 4.98e9 <= log_times[-1] - log_times[0] <= 5.0e9
    assert 0 <= -min(lag) < 10_000_000 and max(lag) <= 0
    # publish_time: the source timestamp, wall time of this run (not the sim-time log_time)
    assert before <= publish_times[0] and publish_times[-1] <= after
    assert np.all(np.diff(publish_times) >= 0)


@pytest.mark.parametrize("executor", ["events", "single"])
def test_publish_time_is_the_source_timestamp(tmp_path, executor):
    h = RosHarness(executor)
    try:
        pub = h.node("talker").create_publisher(Float64, "x", QoSProfile(depth=100,
                                                                          reliability=ReliabilityPolicy.RELIABLE))
        rec = Recorder(h.context, tmp_path / "x.mcap", ["x"], namespace=h.namespace)
        h.adopt(rec.node)
        rec.start()
        assert h.spin_until(lambda: rec.connected(), 10.0)
        sent = []
        for i in range(50):
            sent.append((time.time_ns(), float(i)))
            pub.publish(Float64(data=float(i)))
            sent[-1] += (time.time_ns(),)
            time.sleep(0.002)
        assert rec.drain(h.executor, quiet=0.3, timeout=5.0)
        rec.close()
    finally:
        h.close()
    got = list(BagReader(tmp_path / "x.mcap").messages())
    assert len(got) == 50
    for (t0, value, t1), m in zip(sent, got):
        assert deserialize_message(m.data, Float64).data == value
        assert t0 <= m.publish_time <= t1 <= m.log_time      # taken when published, logged on receipt
    assert [m.sequence for m in got] == list(range(1, 51))   # the publication sequence numbers
    assert rosbags_counts(tmp_path) == {f"{h.namespace}/x": 50}


def test_metadata_yaml_of_another_bag_is_left_alone(tmp_path):
    def record(name: str) -> McapBagWriter:
        w = McapBagWriter(tmp_path / name, metadata_yaml=True).open()
        w.write(w.add_topic("/x", "std_msgs/msg/Float64"), serialize_message(Float64(data=1.0)), 1)
        w.close()
        return w

    first = record("a.mcap")
    assert first.metadata_yaml_path == tmp_path / "metadata.yaml"
    again = record("a.mcap")                      # the same bag, rewritten: replaced
    assert again.metadata_yaml_path == tmp_path / "metadata.yaml"
    other = record("b.mcap")                      # another bag in the same directory: kept
    assert other.metadata_yaml_path is None
    assert bag_info.parse((tmp_path / "metadata.yaml").read_text())["relative_file_paths"] == ["a.mcap"]


@pytest.mark.parametrize("given, expected", [("run.mcap", "run.mcap"), ("out/run.mcap", "out/run.mcap"),
                                             ("my_bag", "my_bag/my_bag_0.mcap"), ("a/b", "a/b/b_0.mcap")])
def test_a_path_without_mcap_is_a_bag_directory(given, expected):
    assert str(bag_file(given)) == expected
