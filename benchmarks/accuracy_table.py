"""Closed-loop accuracy of every controller in both cases of Sec. IV, on the nonlinear plant.

    ./tools/env.sh python benchmarks/accuracy_table.py [--duration 40] [--jobs 2] [--json out.json]

Each row is one deterministic pure-core run (theta_d = 20 deg sin(pi t / 2), metrics over
t >= 20 s): the tuned defaults of every law, the paper's PID gains in SI units, and the paper's
Section IV AFSMC gains (config/paper_gains.yaml), without payload (Case 1) and with 10 kg (Case 2).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

from circhyd_ros.core.closed_loop import simulate
from circhyd_ros.ros.node_params import experiment_from_files

CONFIG = Path(__file__).resolve().parent.parent / "config"
PAPER = str(CONFIG / "paper_gains.yaml")

ROWS = (
    ("afsmc", "tuned", []),
    ("asmc", "tuned", []),
    ("smc", "tuned", []),
    ("pid", "tuned", []),
    ("pid", "paper gains", [PAPER]),
    ("afsmc", "paper gains", [PAPER]),
)


def run_row(job: tuple) -> dict:
    law, label, files, payload, duration = job
    config = experiment_from_files(files, duration=duration, law=law, payload_kg=payload)
    metrics = simulate(config).metrics
    metrics["gains"] = label
    return metrics


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--json", type=Path, default=None, help="also write the rows as JSON")
    args = parser.parse_args()
    jobs = [(law, label, files, payload, args.duration) for payload in (0.0, 10.0) for law, label, files in ROWS]
    with multiprocessing.Pool(args.jobs) as pool:
        results = pool.map(run_row, jobs)
    print("| controller | gains | payload kg | max abs e (deg) | RMS e (deg) | max abs u (V) | RMS u (V) | "
          "saturated % | chattering (V/step) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for m in results:
        if m["finite"]:
            print(f"| {m['controller']} | {m['gains']} | {m['payload_kg']:g} | {m['max_abs_error_deg']:.3f} | "
                  f"{m['rms_error_deg']:.3f} | {m['max_abs_u_v']:.3f} | {m['rms_u_v']:.3f} | "
                  f"{100 * m['saturation_fraction']:.1f} | {m['chattering_v_per_step']:.2e} |")
        else:
            print(f"| {m['controller']} | {m['gains']} | {m['payload_kg']:g} | diverged | | | | | |")
    if args.json:
        args.json.write_text(json.dumps(results, indent=2) + "\n")


if __name__ == "__main__":
    main()
