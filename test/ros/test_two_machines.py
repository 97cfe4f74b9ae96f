"""The real-time loop across a network link (benchmarks/bench_two_machines.py): plant and filter in
one network namespace, the controller in another, joined by a veth pair; the link goes down for
1 s.  The plant's command watchdog nulls the valve while no command can come, and control resumes
when the link returns.  Needs root and ``ip netns`` (these machines have both): without them the
test fails, it does not skip."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.ros import cdr
from circhyd_ros.topics import DIAGNOSTIC_FIELDS, GROUND_TRUTH_FIELDS

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_two_machines as two  # noqa: E402

pytestmark = pytest.mark.ros

DROP_AT, DROP_FOR, DURATION = 2.0, 1.0, 5.5
#: After the link returns: the valve moves again and the joint is back on the reference by then.
RECOVERY = 1.0
MS = 1_000_000


@pytest.fixture
def machines():
    m = two.TwoMachines()
    try:
        yield m.open()
    finally:
        m.close()
        left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert not any(name in left for name in m.names), left


def _series(path: Path, topic: str, fields=None, field: str | None = None):
    """log_times (ns) of ``topic`` in the recording and, with ``fields``, its element ``field``."""
    codec = cdr.LabelledArrayCodec(fields) if fields else None
    times, values = [], []
    for m in BagReader(path).messages(topic):
        times.append(m.log_time)
        values.append(codec.unpack(m.data)[fields.index(field)] if codec else 0.0)
    return np.array(times, dtype=np.int64), np.array(values)


def test_link_down_for_a_second_nulls_the_valve_and_control_resumes(machines, tmp_path):
    run = two.run_loop(machines, tmp_path, DURATION, drop_at=DROP_AT, drop_for=DROP_FOR)
    logs = {name: log.read_text(errors="replace")[-3000:] for name, log in run.logs.items()}
    assert all(code == 0 for code in run.exit_codes.values()), (run.exit_codes, logs)
    plant = run.plant
    assert plant and plant["mode"] == "real time", logs["plant_node"]
    assert plant["watchdog_trips"] >= 1 and plant["watchdog_resumes"] >= 1, plant
    assert plant["watchdog"] == "ok", plant                      # cleared by the end

    t_truth, applied = _series(run.recording, "/plant/ground_truth", GROUND_TRUTH_FIELDS, "applied_command")
    t_valve, _ = _series(run.recording, "/valve_command")
    t_diag, error = _series(run.recording, "/controller/diagnostics", DIAGNOSTIC_FIELDS, "error")
    # sample counts: well below 1 kHz is enough (a loaded machine skips ticks; the behaviour is the point)
    assert t_truth.size > 1000 and t_valve.size > 500, (t_truth.size, t_valve.size)

    cut = (t_truth >= run.down_ns + 50 * MS) & (t_truth < run.up_ns)
    assert cut.sum() > 100                                      # the plant ran on by itself...
    assert np.all(applied[cut] == 0.0)                          # ...with the valve at null
    # nothing crossed the link while it was down (the first ms: packets already on their way)
    assert not np.any((t_valve >= run.down_ns + 20 * MS) & (t_valve < run.up_ns))

    resumed = t_truth >= run.up_ns + RECOVERY * 1e9
    # the valve moves again (most samples: on a loaded machine the 10 ms watchdog may trip again briefly)
    assert resumed.sum() > 100 and np.count_nonzero(applied[resumed]) > 0.5 * resumed.sum()
    assert np.count_nonzero((t_valve >= run.up_ns + RECOVERY * 1e9)) > 0.5 * resumed.sum()
    # back on the reference: the error the second at null built up (the reference moved on) is
    # worked off, to a small part of it (on a loaded machine the loop's own error is larger)
    returning = (t_diag >= run.up_ns) & (t_diag < run.up_ns + RECOVERY * 1e9)
    after = t_diag >= run.up_ns + RECOVERY * 1e9
    peak = float(np.degrees(np.abs(error[returning]).max()))
    rms_after = float(np.degrees(np.sqrt(np.mean(error[after] ** 2))))
    assert rms_after < max(1.0, 0.2 * peak), (peak, rms_after)
