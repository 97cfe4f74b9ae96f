"""``replay`` as a rosbag2 user expects: every message delivered with the defaults (it waits for
matched readers), a rosbag2 bag directory played, a best-effort recording brought to a reliable
reader by a ``--qos-profile-overrides-path`` file.

Delivery is checked by decoding what a reader in this process received and comparing it field by
field with the recording's messages decoded (not by comparing bytes).
"""
from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Float64

from circhyd_ros.bag import qos as qos_yaml
from circhyd_ros.bag.reader import BagReader, BagReadError, bag_files
from circhyd_ros.bag.schema import message_class
from circhyd_ros.bag.writer import McapBagWriter
from circhyd_ros.cli import run_experiment
from circhyd_ros.ros.replay_node import ReplayNode
from test.ros.conftest import RosHarness

from .conftest import PYTHON, plain_equal, python_env, to_plain

BEST_EFFORT = dict(qos_yaml.default_profile(), reliability="best_effort")


@pytest.fixture(scope="module")
def run_recording(tmp_path_factory) -> Path:
    """A 1 s pure-core run as run_experiment records it."""
    out = tmp_path_factory.mktemp("run")
    assert run_experiment.main(["--duration", "1", "--output", str(out), "--quiet"]) == 0
    return out / "run.mcap"


def _recorded(path: Path) -> dict[str, tuple[type, list]]:
    """Per topic with messages: (message class, the messages decoded as plain values)."""
    out: dict[str, tuple[type, list]] = {}
    for file in bag_files(path):
        for m in BagReader(file).messages():
            cls = message_class(m.channel.type)
            out.setdefault(m.topic, (cls, []))[1].append(to_plain(deserialize_message(m.data, cls)))
    return out


def _listen(h: RosHarness, path: Path, reliability=None) -> dict[str, list[bytes]]:
    """Raw subscriptions, keep-all, to every typed topic of ``path`` (reliability as offered
    unless given): what arrives, by topic."""
    listener = h.node("listener")
    got: dict[str, list[bytes]] = {}
    for file in bag_files(path):
        for ch in BagReader(file).channels.values():
            try:
                cls = message_class(ch.type)
            except (ImportError, ValueError):
                continue
            offer = qos_yaml.to_rclpy(qos_yaml.adapt_offer(ch.offered_qos_profiles))
            qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=reliability or offer.reliability,
                             durability=DurabilityPolicy.VOLATILE)
            got.setdefault(ch.topic, [])
            listener.create_subscription(cls, ch.topic, got[ch.topic].append, qos, raw=True)
    return got


def _assert_delivered(recorded: dict[str, tuple[type, list]], got: dict[str, list[bytes]]) -> None:
    for topic, (cls, want) in recorded.items():
        seen = [to_plain(deserialize_message(d, cls)) for d in got[topic]]
        if topic == "/parameter_events":   # live nodes (replay itself) publish there too: the recorded ones, in order
            seen = [s for s in seen if any(plain_equal(s, w) for w in want)]
        assert len(seen) == len(want), f"{topic}: {len(seen)} of {len(want)} delivered"
        assert all(plain_equal(a, b) for a, b in zip(seen, want)), topic


@pytest.mark.ros
@pytest.mark.parametrize("which", ["rosbag2_fixture", "run_experiment"])
def test_replay_with_its_defaults_delivers_every_message(h, which, rosbag2_bag, run_recording):
    """The ``replay`` executable with only ``path`` set: nothing lost at the start (it waits for
    the readers) nor at the end (it waits for their acknowledgements)."""
    path = rosbag2_bag if which == "rosbag2_fixture" else run_recording
    recorded = _recorded(path)
    assert sum(len(m) for _, m in recorded.values()) >= (7 if which == "rosbag2_fixture" else 3000)
    got = _listen(h, path)
    proc = subprocess.Popen([PYTHON, "-m", "circhyd_ros.ros.replay_node", "--ros-args", "-p", f"path:={path}"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=python_env())
    try:
        deadline = time.monotonic() + 60.0
        while proc.poll() is None and time.monotonic() < deadline:
            h.spin_for(0.05)
        h.spin_until(lambda: False, 0.5)
    finally:
        if proc.poll() is None:
            proc.kill()
        output = proc.communicate()[0]
    assert proc.returncode == 0, output
    assert "no reader after" not in output, output          # every topic had its reader before playing
    _assert_delivered(recorded, got)


@pytest.mark.ros
def test_replay_plays_a_rosbag2_bag_directory(h, tmp_path):
    """A bag directory written by ``rosbags`` (an independent rosbag2 writer): metadata.yaml + MCAP."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Float = store.types["std_msgs/msg/Float64"]
    bag = tmp_path / "bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/dir_topic", "std_msgs/msg/Float64", typestore=store)
        for i in range(100):
            writer.write(conn, 1_000_000_000 + i * 1_000_000, store.serialize_cdr(Float(data=i / 7.0), Float.__msgtype__))
    assert (bag / "metadata.yaml").is_file() and len(bag_files(bag)) == 1
    got = _listen(h, bag)
    replay = h.adopt(ReplayNode(context=h.context, namespace=h.namespace,
                                parameter_overrides=[Parameter("path", value=str(bag))]))
    result = replay.play(h.executor)
    h.spin_until(lambda: len(got["/dir_topic"]) >= 100, 5.0)
    assert result.published == {"/dir_topic": 100} and result.unread == []
    assert [deserialize_message(d, Float64).data for d in got["/dir_topic"]] == [i / 7.0 for i in range(100)]


def test_bag_files_follow_metadata_yaml_else_the_names(tmp_path):
    from circhyd_ros.bag import metadata as bag_info

    for name in ("b_1.mcap", "a_0.mcap"):
        with McapBagWriter(tmp_path / name):
            pass
    assert [f.name for f in bag_files(tmp_path)] == ["a_0.mcap", "b_1.mcap"]     # no metadata.yaml: by name
    info = bag_info.bag_metadata([], file_name="b_1.mcap", starting_time_ns=0, duration_ns=0, message_count=0)
    info["relative_file_paths"] = ["b_1.mcap", "a_0.mcap"]
    (tmp_path / "metadata.yaml").write_text(bag_info.metadata_yaml(info))
    assert [f.name for f in bag_files(tmp_path)] == ["b_1.mcap", "a_0.mcap"]     # metadata.yaml's order
    assert bag_files(tmp_path / "a_0.mcap") == [tmp_path / "a_0.mcap"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(BagReadError, match="holds no .mcap file"):
        bag_files(tmp_path / "empty")
    with pytest.raises(BagReadError, match="does not exist"):
        bag_files(tmp_path / "missing")


def _best_effort_recording(path: Path, n: int = 50) -> Path:
    with McapBagWriter(path) as w:
        cid = w.add_topic("/best_effort_topic", "std_msgs/msg/Float64", [BEST_EFFORT])
        for i in range(n):
            w.write(cid, serialize_message(Float64(data=float(i))), 1_000_000_000 + i * 1_000_000)
    return path


@pytest.mark.ros
def test_a_best_effort_recording_reaches_a_reliable_reader_only_with_a_qos_override(h, tmp_path):
    path = _best_effort_recording(tmp_path / "be.mcap")
    overrides = tmp_path / "overrides.yaml"
    overrides.write_text("/best_effort_topic:\n  reliability: reliable\n  history: keep_last\n  depth: 100\n")
    got = _listen(h, path, reliability=ReliabilityPolicy.RELIABLE)["/best_effort_topic"]
    for i, extra in enumerate(([], [Parameter("qos_profile_overrides_path", value=str(overrides))])):
        got.clear()
        replay = h.adopt(ReplayNode(context=h.context, namespace=h.namespace, node_name=f"replay_{i}",
                                    parameter_overrides=[Parameter("path", value=str(path)),
                                                         Parameter("wait_timeout", value=1.0), *extra]))
        result = replay.play(h.executor)
        h.spin_until(lambda: len(got) >= 50, 2.0 if extra else 0.5)
        if not extra:   # best effort offered, reliable requested: incompatible, never matched
            assert result.unread == ["/best_effort_topic"] and got == []
        else:
            assert result.unread == []
            assert [deserialize_message(d, Float64).data for d in got] == [float(k) for k in range(50)]
        h.executor.remove_node(replay)
        replay.destroy_node()


def test_qos_overrides_take_rosbag2s_defaults_for_what_they_do_not_set():
    profiles = qos_yaml.load_overrides("best_effort_topic:\n  reliability: best_effort\n"
                                       "/b:\n  durability: transient_local\n  deadline: {sec: 1, nsec: 5}\n")
    assert profiles["/best_effort_topic"] == BEST_EFFORT                   # a relative name taken as absolute
    assert profiles["/b"]["durability"] == "transient_local" and profiles["/b"]["reliability"] == "reliable"
    assert profiles["/b"]["deadline"] == {"sec": 1, "nsec": 5}
    for bad, says in (("/a: {reliability: sometimes}", "unknown policy"), ("/a: {deadline: {sec: 1}}", "deadline"),
                      ("/a: {reliabilty: reliable}", "unknown QoS policy reliabilty"), ("- /a", "mapping"),
                      ("/a: {depth: many}", "/a")):
        with pytest.raises(qos_yaml.QosFormatError, match=says):
            qos_yaml.load_overrides(bad)


@pytest.mark.ros
def test_replay_with_a_bad_qos_override_file_says_so_in_one_line(tmp_path):
    path = _best_effort_recording(tmp_path / "be.mcap")
    bad = tmp_path / "bad.yaml"
    bad.write_text("/best_effort_topic: {reliability: sometimes}\n")
    for file, says in ((bad, "unknown policy 'sometimes'"), (tmp_path / "none.yaml", "No such file")):
        proc = subprocess.run([PYTHON, "-m", "circhyd_ros.ros.replay_node", "--ros-args", "-p", f"path:={path}",
                               "-p", f"qos_profile_overrides_path:={file}"],
                              capture_output=True, text=True, env=python_env(), timeout=60)
        out = proc.stdout + proc.stderr
        assert proc.returncode == 1 and says in out and "Traceback" not in out, out
