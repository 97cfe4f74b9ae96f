"""benchmarks/bench_discovery.py: one trial sees every link come up (the figures it prints are not asserted)."""
from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_discovery  # noqa: E402


def test_a_trial_times_every_link():
    row = bench_discovery.trial(settle=0.2, timeout=10.0)
    assert list(row) == list(bench_discovery.EVENTS)
    assert all(math.isfinite(v) and v >= 0.0 for v in row.values()), row
