"""Throughput and peak memory of ``report`` on a large recording.

    ./tools/env.sh python benchmarks/bench_report.py [--size-mb 300] [--compression zstd] [--keep]
    ./tools/env.sh python benchmarks/bench_report.py --recording KEPT.mcap   # measure again on a kept one

Makes a recording of about ``--size-mb`` MB in a temporary directory: a 20 s pure-core run
(sensor noise included, so it compresses as a real one) repeated until the size is reached,
written by :func:`~circhyd_ros.ros.series_recording.write_series_recording` (the topics,
layouts and chunking of ``run_experiment --output``).  Then, each in a fresh subprocess whose
peak RSS is taken with ``resource.getrusage(RUSAGE_CHILDREN)``: reading the series alone
(``series_from_recording``) and the whole ``report`` command (metrics and both figures).
Prints MB/s (file size / wall time, and per CPU second: a loaded machine stretches the wall
time) and peak RSS; the recording is deleted unless ``--keep``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # measure this checkout

WRAPPER = ("import resource, subprocess, sys; p = subprocess.run(sys.argv[1:]); "
           "r = resource.getrusage(resource.RUSAGE_CHILDREN); "
           "print('usage', r.ru_maxrss, r.ru_utime + r.ru_stime, file=sys.stderr); sys.exit(p.returncode)")
READ_SERIES = """
import sys, time
from circhyd_ros.report.series import recording_metrics, series_from_recording
t0 = time.perf_counter()
rec = series_from_recording(sys.argv[1])
m = recording_metrics(rec)
print(time.perf_counter() - t0, len(rec["time"]), m["rms_error_deg"])
"""


def make_recording(path: Path, size_mb: float, compression: str) -> tuple[int, float]:
    """A recording of about ``size_mb`` MB at ``path``: (samples, seconds it took to write)."""
    import numpy as np

    from circhyd_ros.core.closed_loop import ExperimentConfig, SimulationResult, simulate
    from circhyd_ros.ros.series_recording import write_series_recording

    base = simulate(ExperimentConfig(duration=20.0))
    probe = path.with_name("probe.mcap")
    write_series_recording(base, probe, compression=compression)
    per_sample = probe.stat().st_size / len(base["time"])
    probe.unlink()
    n = int(size_mb * 1e6 / per_sample)
    reps = -(-n // len(base["time"]))
    series = {k: np.tile(v, reps)[:n] for k, v in base.series.items()}
    config = ExperimentConfig(duration=n * base.config.timing.sample_period)
    t0 = time.perf_counter()
    write_series_recording(SimulationResult(config, series, {}), path, compression=compression)
    return n, time.perf_counter() - t0


def measure(args: list[str]) -> tuple[float, float, float, str]:
    """(wall s, CPU s, peak RSS MB, stdout) of ``python args...`` in a fresh subprocess (started
    by a small wrapper, so that RUSAGE_CHILDREN holds that one process only)."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", WRAPPER, sys.executable, *args], capture_output=True, text=True,
                          env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"bench_report: {' '.join(args[:3])} failed ({proc.returncode}): {proc.stderr.strip()}")
    _, peak_kib, cpu = proc.stderr.strip().splitlines()[-1].split()     # ru_maxrss: KiB on Linux
    return wall, float(cpu), int(peak_kib) / 1024.0, proc.stdout


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size-mb", type=float, default=300.0)
    parser.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd")
    parser.add_argument("--keep", action="store_true", help="keep the recording (its path is printed)")
    parser.add_argument("--recording", type=Path, default=None, metavar="MCAP",
                        help="measure this recording instead of making one (e.g. one kept by --keep)")
    parser.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = parser.parse_args(argv)
    if not args.size_mb > 0:
        parser.error("--size-mb must be positive")
    if args.recording is not None and not args.recording.is_file():
        parser.error(f"--recording {args.recording}: no such file")
    work = Path(tempfile.mkdtemp(prefix="bench_report_"))
    try:
        if args.recording is None:
            path = work / "run.mcap"
            _, write_s = make_recording(path, args.size_mb, args.compression)
            written = f"{args.compression}, written in {write_s:.1f} s"
        else:
            path, written = args.recording, "given"
        size_mb = path.stat().st_size / 1e6
        rows = {}
        wall, cpu, rss, out = measure(["-c", READ_SERIES, str(path)])
        read_s = float(out.split()[0])
        samples = int(out.split()[1])
        print(f"recording: {path} {size_mb:.1f} MB, {samples} samples ({samples / 1000:.0f} s at 1 kHz), {written}")
        rows["series"] = {"wall_s": wall, "cpu_s": cpu, "read_s": read_s, "peak_rss_mb": rss,
                          "mb_per_s": size_mb / read_s, "mb_per_s_wall": size_mb / wall}
        print(f"series_from_recording + metrics: {read_s:.2f} s ({size_mb / read_s:.1f} MB/s); process "
              f"{wall:.2f} s wall ({size_mb / wall:.1f} MB/s), {cpu:.2f} s CPU, peak RSS {rss:.0f} MB")
        wall, cpu, rss, _ = measure(["-m", "circhyd_ros.cli.report", str(path), "--output", str(work / "report")])
        rows["report"] = {"wall_s": wall, "cpu_s": cpu, "peak_rss_mb": rss, "mb_per_s_wall": size_mb / wall,
                          "mb_per_cpu_s": size_mb / cpu}
        print(f"report (metrics, tracking.png, adaptation.png): {wall:.2f} s wall ({size_mb / wall:.1f} MB/s), "
              f"{cpu:.2f} s CPU ({size_mb / cpu:.1f} MB per CPU s), peak RSS {rss:.0f} MB")
        print(f"(load average during the run: {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs)")
        if args.json is not None:
            args.json.write_text(json.dumps({"size_mb": size_mb, "compression": args.compression if args.recording
                                             is None else "as given",
                                             "samples": samples, **rows}, indent=2) + "\n")
    finally:
        if args.keep and args.recording is None:
            print(f"kept {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
