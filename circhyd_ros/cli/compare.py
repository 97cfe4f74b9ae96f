"""The paper's controller comparison (Figs. 9 and 10): 16 runs, a table, overlaid figures.

    compare --output comparison            # Case 1 and 2 x PID, SMC, ASMC, AFSMC x tuned, paper gains
    compare --quick --laws pid afsmc       # a smoke test: 2 s runs

Writes OUTPUT/comparison.md, comparison.csv, case1.png, case2.png (tuned gains),
case1_paper_gains.png, case2_paper_gains.png, and per run runs/<case>_<law>_<gains>.json and its
recording runs/<case>_<law>_<gains>.mcap (``--no-record`` to skip the recordings).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

from circhyd_ros.cli.main import command_parser

QUICK_DURATION = 2.0


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from circhyd_ros.report.cluster import add_scheduler_argument
    from circhyd_ros.report.comparison import ABORT_ERROR_DEG, GAIN_SETS, LAWS, add_engine_argument

    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--duration", type=float, default=None,
                        help=f"simulated seconds per run (default 40, {QUICK_DURATION:g} with --quick)")
    parser.add_argument("--output", type=Path, default=Path("comparison"), metavar="DIR",
                        help="directory for the table, figures and per-run metrics")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes")
    parser.add_argument("--laws", nargs="+", default=list(LAWS), metavar="LAW",
                        help=f"control laws ({', '.join(LAWS)}); commas also separate")
    parser.add_argument("--gains", nargs="+", default=list(GAIN_SETS), metavar="SET",
                        help="gain sets: tuned (this package's defaults), paper (config/paper_gains.yaml)")
    parser.add_argument("--cases", nargs="+", type=int, default=[1, 2], metavar="N",
                        help="1: no payload, 2: 10 kg payload")
    parser.add_argument("--quick", action="store_true", help=f"short runs ({QUICK_DURATION:g} s) for smoke tests")
    parser.add_argument("--abort-error-deg", type=float, default=ABORT_ERROR_DEG, metavar="DEG",
                        help="stop a run once |theta_d - x1| exceeds this (0: run every run to the end)")
    parser.add_argument("--no-record", action="store_true", help="do not write a recording of each run")
    add_engine_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_scheduler_argument(parser)
    args = parser.parse_args(argv)
    args.laws = [law for item in args.laws for law in item.split(",") if law]
    args.gains = [g for item in args.gains for g in item.split(",") if g]
    if args.duration is None:
        args.duration = QUICK_DURATION if args.quick else 40.0
    if not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    if not (math.isfinite(args.abort_error_deg) and args.abort_error_deg >= 0):
        parser.error("--abort-error-deg must be a non-negative number")
    return args


def main(argv: list[str] | None = None, record=None) -> int:
    """Console script ``compare``; ``record(result, path)`` may record each run (see comparison)."""
    args = parse_args(argv)
    from circhyd_ros.report.cluster import SchedulerError, campaign_executor
    from circhyd_ros.report.comparison import comparison_runs, run_comparison, write_comparison

    if record is None and not args.no_record:
        from circhyd_ros.ros.series_recording import write_series_recording as record

    try:
        specs = comparison_runs(args.laws, args.gains, args.cases, args.duration, args.engine)
    except ValueError as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 2
    abort = args.abort_error_deg or None
    progress = None if args.quiet else (lambda line: print(line, flush=True))
    if not args.quiet:
        where = (f"on {args.scheduler}" if args.scheduler else f"in {min(args.jobs, len(specs))} processes")
        print(f"compare: {len(specs)} runs of {args.duration:g} s {where}", flush=True)
    started = time.perf_counter()
    try:
        with campaign_executor(args.scheduler) as executor:
            outcomes = run_comparison(specs, jobs=args.jobs, record=record,
                                      output_dir=args.output if record is not None else None,
                                      progress=progress, abort_error_deg=abort, executor=executor)
    except SchedulerError as exc:
        print(f"compare: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("compare: interrupted", file=sys.stderr)
        return 130
    try:
        written = write_comparison(outcomes, args.output)
    except OSError as exc:
        print(f"compare: cannot write to {args.output}: {exc}", file=sys.stderr)
        return 1
    counts: dict[str, int] = {}
    for o in outcomes:
        counts[o.status] = counts.get(o.status, 0) + 1
    summary = ", ".join(f"{n} {status}" for status, n in sorted(counts.items()))
    print(f"compare: {len(outcomes)} runs ({summary}) in {time.perf_counter() - started:.1f} s; "
          f"wrote {len(written)} files to {args.output} ({args.output / 'comparison.md'})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
