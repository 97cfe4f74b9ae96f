"""SIGKILL in the middle of a recording: every complete chunk stays readable, the loss is bounded."""
from __future__ import annotations

import signal
import subprocess
import time

from circhyd_ros.bag.reader import BagReader

from .conftest import PYTHON, python_env

FLUSH = 0.2
SCRIPT = r"""
import struct, sys, time
from circhyd_ros.bag.writer import ThreadedBagWriter
w = ThreadedBagWriter(sys.argv[1], flush_interval=float(sys.argv[2]), compression="zstd").open()
cid = w.add_topic("/x", "std_msgs/msg/Float64")
t0 = time.monotonic()
print(time.time_ns(), flush=True)
i = 0
while True:                      # 1 kHz, stamped with the index: the reader can tell what is missing
    now = time.time_ns()
    w.write(cid, b"\x00\x01\x00\x00" + struct.pack("<d", float(i)), now)
    i += 1
    time.sleep(max(0.0, t0 + i * 1e-3 - time.monotonic()))
"""


def test_sigkill_keeps_complete_chunks_and_bounds_the_loss(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([PYTHON, "-c", SCRIPT, str(path), str(FLUSH)], stdout=subprocess.PIPE, text=True,
                            env=python_env())
    try:
        start_ns = int(proc.stdout.readline())
        time.sleep(1.5)
        killed_ns = time.time_ns()
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        if proc.poll() is None:
            proc.kill()
    reader = BagReader(path)
    values = [m for m in reader.messages()]
    assert not reader.report.complete and reader.report.stopped_at is not None
    assert "end of file" in reader.report.reason or "truncated" in reader.report.reason
    import struct
    got = [struct.unpack_from("<d", m.data, 4)[0] for m in values]
    assert got == [float(i) for i in range(len(got))]            # a prefix, nothing skipped
    # Everything received more than flush_interval (+ scheduling slack) before the kill is on disk.
    last_log = values[-1].log_time
    assert killed_ns - last_log < (FLUSH + 0.25) * 1e9, (killed_ns - last_log) / 1e9
    assert len(got) > 0.5 * (killed_ns - start_ns) / 1e6 - 1000 * (FLUSH + 0.25)
