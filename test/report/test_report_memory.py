"""``report`` on a long recording: memory per recorded sample, and the metrics to the bit.

The recordings are a 10 s pure-core run repeated (sensor noise included, so they compress as a
real one), written by the package's own writer with zstd, like benchmarks/bench_report.py's.
"""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from circhyd_ros.core.closed_loop import ExperimentConfig, SimulationResult, simulate
from circhyd_ros.report.recordings import report_recording
from circhyd_ros.ros.series_recording import write_series_recording

REPO_ROOT = Path(__file__).resolve().parents[2]
SECONDS = (20, 80)
#: Peak memory a recorded sample may add to a report (metrics and both figures).  Measured:
#: 182 B; the reader that kept each message block and joined them at the end: 332 B.
MAX_BYTES_PER_SAMPLE = 250
PEAK_RSS = textwrap.dedent("""
    import sys
    from circhyd_ros.report.recordings import report_recording

    def status(key):
        for line in open("/proc/self/status"):
            if line.startswith(key):
                return int(line.split()[1]) * 1024

    before = status("VmRSS")
    report_recording(sys.argv[1], sys.argv[2])
    print(status("VmHWM") - before)
""")


@pytest.fixture(scope="module")
def long_runs(tmp_path_factory):
    """{seconds: (recording, the run it holds)}: a 20 s run, and the same repeated to 80 s."""
    base = simulate(ExperimentConfig(duration=float(SECONDS[0])))
    folder = tmp_path_factory.mktemp("long")
    runs = {}
    for seconds in SECONDS:
        reps = seconds // SECONDS[0]
        n = reps * base["time"].size
        series = {k: np.tile(v, reps) for k, v in base.series.items()}
        series["time"] = np.arange(n) * base.config.timing.sample_period
        result = base if reps == 1 else SimulationResult(
            ExperimentConfig(duration=n * base.config.timing.sample_period), series, {})
        path = folder / f"run{seconds}.mcap"
        write_series_recording(result, path, compression="zstd")
        runs[seconds] = path, result
    return runs


def _peak_growth(path: Path, output: Path) -> int:
    """Peak RSS over the RSS after the imports (bytes) of a fresh process reporting ``path``."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(REPO_ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", PEAK_RSS, str(path), str(output)], capture_output=True,
                          text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return int(proc.stdout.split()[-1])


def test_memory_per_recorded_sample_is_bounded(long_runs, tmp_path):
    growth = {s: _peak_growth(path, tmp_path / str(s)) for s, (path, _) in long_runs.items()}
    samples = {s: result["time"].size for s, (_, result) in long_runs.items()}
    short, long = SECONDS
    per_sample = (growth[long] - growth[short]) / (samples[long] - samples[short])
    assert per_sample < MAX_BYTES_PER_SAMPLE, (growth, per_sample)


def test_metrics_are_the_runs_to_the_last_digit(long_runs, tmp_path):
    """What report reads back from the file is what the run computed, bit for bit."""
    path, result = long_runs[SECONDS[0]]
    reported = report_recording(path, tmp_path).metrics
    for key in ("max_abs_error_deg", "rms_error_deg", "iae_deg_s", "rms_u_v", "max_abs_u_v", "saturation_fraction",
                "chattering_v_per_step", "samples", "phi_hat_final", "k_fs_final"):
        assert reported[key] == result.metrics[key], key
    assert reported["window_start_s"] == pytest.approx(result.metrics["window_start_s"], abs=1e-12)  # time from stamps
    assert reported["samples_missing"] == 0 and reported["angle_source"] == "angle"
