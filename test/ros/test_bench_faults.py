"""bench_faults.py: the campaign's recovery arithmetic, and a one-fault smoke run that prints its
table and finite figures (no timing is asserted: the machine is shared)."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_faults.py"
sys.path.insert(0, str(BENCH.parent))
from bench_faults import last_above  # noqa: E402

S = 1_000_000_000


def test_recovery_is_the_last_sample_above_the_level_after_the_input_returns():
    stamps = [k * S // 10 for k in range(30)]                  # 0.0 .. 2.9 s
    errors = [5.0] * 10 + [2.0, 0.5, 3.0] + [0.2] * 17         # last above 1 deg at 1.2 s
    assert last_above(stamps, errors, 1 * S, 1.0) == pytest.approx(0.2)
    assert last_above(stamps, errors, 2 * S, 1.0) == 0.0       # already under when the input returned
    assert last_above(stamps, errors[:12] + [3.0] * 18, 1 * S, 1.0) is None   # still above at the end


@pytest.mark.ros
def test_one_fault_one_repetition_prints_the_table_with_finite_figures(tmp_path):
    out = tmp_path / "faults.json"
    env = dict(os.environ)        # ROS_AUTOMATIC_DISCOVERY_RANGE and ROS_DOMAIN_ID from conftest
    proc = subprocess.run([sys.executable, str(BENCH), "--repeat", "1", "--faults", "plant_stall",
                           "--warmup", "1", "--baseline", "1", "--after", "1.5", "--json", str(out)],
                          env=env, capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    rows = [line.split() for line in proc.stdout.splitlines() if line.startswith("plant_stall ")]
    assert [r[1] for r in rows] == ["1", "worst"], proc.stdout
    (result,) = json.loads(out.read_text())
    assert result["fault"] == "plant_stall" and result["samples"] > 1000
    assert math.isfinite(result["steady_max_deg"]) and math.isfinite(result["worst_deg"])
    assert result["worst_deg"] >= 0.0 and isinstance(result["valve_nulled"], bool)
    for key in ("under_1deg_s", "back_to_steady_s"):
        assert result[key] is None or math.isfinite(result[key]), result


def test_an_unknown_fault_is_one_line_and_a_non_zero_exit():
    proc = subprocess.run([sys.executable, str(BENCH), "--faults", "meteor"], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 and "meteor" in proc.stderr
