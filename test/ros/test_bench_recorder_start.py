"""benchmarks/bench_recorder_start.py with a recorder that starts a second after the loop: armed by
the recorder (``arm:=controller``, as ``hip.launch.py record:=true``), the controller's control is
in the file from its first sample; autostarted, it is not (so the check can fail)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_recorder_start  # noqa: E402


def test_armed_by_the_recorder_the_control_is_recorded_from_its_first_sample(tmp_path):
    activated, at_zero, before = bench_recorder_start.trial(tmp_path, run=1.0, arm=True, recorder_delay=1.0)["control"]
    assert math.isfinite(activated)
    assert at_zero, "the first recorded reference is not the trajectory's t = 0 sample"
    assert before, "a loop topic's first message was logged after the control began"


def test_autostarted_before_the_recorder_the_start_of_the_control_is_missed(tmp_path):
    activated, at_zero, _ = bench_recorder_start.trial(tmp_path, run=1.0, recorder_delay=1.0)["control"]
    assert math.isnan(activated) and not at_zero
