"""``circhyd reindex``: a recording whose recorder was SIGKILLed is made whole again.

The recorder is the real executable in its own process, killed mid-run; after the reindex the
file opens in readers that need its summary (mcap's seeking reader, ``rosbags`` through
``metadata.yaml``) and holds every message the killed file's complete chunks held.
"""
from __future__ import annotations

import signal
import struct
import subprocess
import time

import pytest
from mcap.reader import SeekingReader
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader as RosbagsReader
from std_msgs.msg import Float64

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.bag.writer import McapBagWriter
from circhyd_ros.cli.reindex import main as reindex_main
from test.ros.conftest import RosHarness

from .conftest import PYTHON, python_env
from .test_bag_directory import rosbags_counts

pytestmark = pytest.mark.ros

TOPICS = ("a", "b", "c")


def _values(path, topic: str) -> list[float]:
    return [struct.unpack_from("<d", m.data, 4)[0] for m in BagReader(path).messages(topic)]


@pytest.mark.parametrize("compression", ["none", "zstd"])
def test_a_sigkilled_recording_reindexed_opens_everywhere_with_every_message(tmp_path, compression, capfd):
    h = RosHarness()
    bag = tmp_path / "bag"
    path = bag / "bag_0.mcap"
    proc = subprocess.Popen([PYTHON, "-m", "circhyd_ros.ros.recorder_node", "--ros-args", "-p", f"path:={bag}",
                             "-p", f"namespace:={h.namespace}", "-p", f"compression:={compression}",
                             "-p", "flush_interval:=0.2"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=python_env())
    try:
        node = h.node("talker")
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        pubs = {t: node.create_publisher(Float64, t, qos) for t in TOPICS}
        assert h.spin_until(lambda: proc.poll() is not None or all(p.get_subscription_count() for p in pubs.values()),
                            20.0)
        assert proc.poll() is None, proc.communicate()[0]
        t0 = time.monotonic()
        for i in range(1500):                      # 1.5 s at 1 kHz, then the kill mid-run
            for pub in pubs.values():
                pub.publish(Float64(data=float(i)))
            time.sleep(max(0.0, t0 + (i + 1) * 1e-3 - time.monotonic()))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
        h.close()
    streamed = BagReader(path)
    held = streamed.message_counts()
    assert not streamed.report.complete and not (bag / "metadata.yaml").exists()
    assert all(held[f"{h.namespace}/{t}"] > 500 for t in TOPICS), held       # the complete chunks
    before = {t: _values(path, f"{h.namespace}/{t}") for t in TOPICS}
    with pytest.raises(FileNotFoundError, match="metadata"):
        RosbagsReader(bag)                        # no metadata.yaml: not a bag directory yet
    original = path.read_bytes()

    assert reindex_main([str(path)]) == 0
    out = capfd.readouterr().out
    assert f"recovered {sum(held.values())} messages" in out and "dropped:" in out, out

    repaired = BagReader(path)
    assert repaired.report.ok and repaired.message_counts() == held
    assert {t: _values(path, f"{h.namespace}/{t}") for t in TOPICS} == before
    for v in before.values():                     # what was sent, in order, none twice or altered (a loaded
        assert all(x == int(x) and 0 <= x < 1500 for x in v)        # machine's KEEP_LAST 10 may drop a sample)
        assert all(a < b for a, b in zip(v, v[1:])) and v[0] < 50
    with open(path, "rb") as f:                   # mcap's seeking reader: through the summary
        seeking = SeekingReader(f)
        summary = seeking.get_summary()
        assert summary is not None and summary.chunk_indexes
        counts = {summary.channels[c].topic: n for c, n in summary.statistics.channel_message_counts.items()}
        assert {t: n for t, n in counts.items() if n} == {t: n for t, n in held.items() if n}
        assert sum(1 for _ in seeking.iter_messages()) == sum(held.values())
    assert rosbags_counts(bag) == {t: n for t, n in held.items() if n}
    assert (bag / "bag_0.mcap.damaged").read_bytes() == original
    meta = repaired.rosbag2_metadata
    assert meta["message_count"] == sum(held.values())
    assert reindex_main([str(bag)]) == 0           # again, on the bag directory: nothing to do
    assert "complete already" in capfd.readouterr().out


def _killed_file(path, messages: int, chunk_size: int = 4096) -> bytes:
    w = McapBagWriter(path, chunk_size=chunk_size).open()
    cid = w.add_topic("/x", "std_msgs/msg/Float64")
    for i in range(messages):
        w.write(cid, serialize_message(Float64(data=float(i))), 1_000 + i)
    w.flush()
    w._file.close()                                # as a SIGKILL leaves it: no summary, no footer
    return path.read_bytes()


def test_a_damaged_chunk_is_dropped_and_said(tmp_path, capfd):
    path = tmp_path / "run.mcap"
    data = bytearray(_killed_file(path, 2000))
    reader = BagReader(path)
    chunk_starts = []
    pos = 8
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:
            chunk_starts.append(pos)
        pos += 9 + length
    assert len(chunk_starts) > 3 and reader.message_counts()["/x"] == 2000
    data[chunk_starts[1] + 200] ^= 0xFF            # a bit flip inside the second chunk's messages
    data += b"\x06\xff\xff"                        # and a torn record at the end
    path.write_bytes(bytes(data))
    held = BagReader(path).message_counts()["/x"]
    assert held < 2000
    assert reindex_main([str(path), "--no-backup"]) == 0
    out = capfd.readouterr().out
    assert "chunk 1 at bytes" in out and "CRC" in out and "the last 3 bytes" in out, out
    assert BagReader(path).report.ok and BagReader(path).message_counts()["/x"] == held
    assert not (tmp_path / "run.mcap.damaged").exists()


@pytest.mark.parametrize("content, why", [(b"not a recording at all", "not an MCAP file"),
                                          (b"\x89MCAP0\r\n\x01\x10\x00\x00", "header"),
                                          (None, "not one complete message")])
def test_a_file_that_cannot_be_repaired_is_one_line_and_status_1(tmp_path, capfd, content, why):
    path = tmp_path / "run.mcap"
    if content is None:
        w = McapBagWriter(path).open()
        w.add_topic("/x", "std_msgs/msg/Float64")
        w._file.close()                            # killed before the first chunk
        content = path.read_bytes()
    path.write_bytes(content)
    assert reindex_main([str(path)]) == 1
    err = capfd.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("reindex: ") and why in err[0], err
    assert path.read_bytes() == content and list(tmp_path.iterdir()) == [path]   # left as it was
