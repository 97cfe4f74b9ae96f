"""Lock-step throughput of this checkout and of another one, side by side, alternating.

    git archive <commit> | tar -x -C /tmp/baseline
    ./tools/env.sh python benchmarks/bench_lockstep_ab.py --baseline /tmp/baseline [--seconds 10] [--repeat 3]

Each run is a fresh process that puts its checkout first on ``sys.path`` and calls
``bench_graph.lockstep_three_nodes`` and ``bench_graph.lockstep_run_graph`` (EventsExecutor)
after a 0.5 s warm-up run (imports and compiled kernels loaded before anything is timed):
simulated steps per wall second (``run_graph``: whole call and steady) and per CPU second of the
process (less sensitive to other load on the machine).  Runs alternate baseline / this
checkout; prints every run, then the medians and this checkout's ratio to the baseline's.
Set your own ROS_DOMAIN_ID.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RUN = """
import json, os, sys, time
sys.path.insert(0, os.path.join(sys.argv[1], "benchmarks"))
import bench_graph
seconds = float(sys.argv[2])
samples = round(seconds * 1000)
bench_graph.lockstep_three_nodes("events", 0.5)      # warm-up: imports, compiled-kernel caches
c0 = time.process_time()
three = bench_graph.lockstep_three_nodes("events", seconds)
c1 = time.process_time()
whole, steady = bench_graph.lockstep_run_graph("events", seconds)
c2 = time.process_time()
print(json.dumps({"three nodes": three, "three nodes per CPU s": samples / (c1 - c0), "run_graph": whole,
                  "run_graph steady": steady, "run_graph per CPU s": samples / (c2 - c1)}))
"""


def run(checkout: Path, seconds: float) -> dict[str, float]:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    proc = subprocess.run([sys.executable, "-c", RUN, str(checkout), str(seconds)], cwd=checkout, env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-1:] or ["(no output)"]
        raise RuntimeError(f"{checkout}: exit {proc.returncode}: {tail[0]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", type=Path, required=True, help="the other checkout (a directory)")
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    if not (args.baseline / "circhyd_ros").is_dir() or not (args.baseline / "benchmarks" / "bench_graph.py").is_file():
        parser.error(f"--baseline {args.baseline}: not a circhyd_ros checkout")
    if not args.seconds > 0 or args.repeat < 1:
        parser.error("--seconds must be positive and --repeat at least 1")
    checkouts = {"baseline": args.baseline.resolve(), "this": ROOT}
    rows: dict[str, list[dict[str, float]]] = {name: [] for name in checkouts}
    for i in range(args.repeat):
        for name, checkout in checkouts.items():
            try:
                row = run(checkout, args.seconds)
            except RuntimeError as exc:
                print(f"run {i + 1} {name}: failed: {exc}", flush=True)
                continue
            rows[name].append(row)
            print(f"run {i + 1} {name}: " + ", ".join(f"{k} {v:,.0f}" for k, v in row.items())
                  + f" (load {os.getloadavg()[0]:.1f})", flush=True)
    if not all(rows.values()):
        print("bench_lockstep_ab: no complete pair of runs", file=sys.stderr)
        return 1
    print(f"medians over {args.repeat} runs, steps/s ({os.cpu_count()} CPUs):")
    for key in rows["this"][0]:
        base, this = (statistics.median(r[key] for r in rows[name]) for name in checkouts)
        print(f"  {key}: baseline {base:,.0f}, this checkout {this:,.0f} ({this / base:.2f}x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
