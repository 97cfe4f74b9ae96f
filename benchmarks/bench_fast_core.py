"""Closed-loop throughput, scalar core against the Numba fast core, in runs per minute of one core.

    ./tools/env.sh python benchmarks/bench_fast_core.py [--duration 40] [--law afsmc] [--scalar-runs 2]

Each run is the paper's sine with the nonlinear plant, sensor and tracking filter, a new sensor
seed per run.  CPU time (time.process_time), not wall.  The fast core is measured for 1, 16
and 256 runs (kernels loaded from the cache beforehand, that load timed apart).  The scalar core
is measured over ``--scalar-runs`` runs and its 16 and 256 figures are extrapolated from that
per-run cost (marked "extrapolated"): 256 scalar 40 s runs take about ten minutes.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import argparse
import dataclasses
import time

from circhyd_ros.core.closed_loop import ExperimentConfig, simulate
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.fast.simulate import simulate_fast
from circhyd_ros.core.params import SensorParameters


def _configs(law: str, duration: float, runs: int) -> list[ExperimentConfig]:
    base = ExperimentConfig(law=law, duration=duration)
    return [dataclasses.replace(base, sensor=SensorParameters(seed=1 + i)) for i in range(runs)]


def _cpu(run, configs) -> float:
    t0 = time.process_time()
    for config in configs:
        run(config)
    return time.process_time() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0, help="simulated seconds per run")
    parser.add_argument("--law", default="afsmc", choices=list(LAWS))
    parser.add_argument("--scalar-runs", type=int, default=2, help="scalar runs actually timed")
    args = parser.parse_args()
    if not (args.duration > 0.0 and args.scalar_runs >= 1):
        parser.error("--duration must be positive and --scalar-runs at least 1")
    t0 = time.process_time()
    simulate_fast(ExperimentConfig(law=args.law, duration=0.01))
    print(f"fast core: kernels compiled or loaded from the cache in {time.process_time() - t0:.2f} s CPU "
          "(once per process)")
    scalar_per_run = _cpu(simulate, _configs(args.law, args.duration, args.scalar_runs)) / args.scalar_runs
    print(f"{args.law}, {args.duration:g} s runs, CPU time of one core")
    print(f"{'runs':>5} {'scalar CPU s':>14} {'scalar runs/min':>16} {'fast CPU s':>11} {'fast runs/min':>14} "
          f"{'speed-up':>9}")
    for runs in (1, 16, 256):
        fast = _cpu(simulate_fast, _configs(args.law, args.duration, runs))
        scalar = scalar_per_run * runs
        note = "" if runs <= args.scalar_runs else "  (scalar extrapolated)"
        print(f"{runs:5d} {scalar:14.2f} {60.0 * runs / scalar:16.1f} {fast:11.2f} {60.0 * runs / fast:14.1f} "
              f"{scalar / fast:8.1f}x{note}")


if __name__ == "__main__":
    main()
