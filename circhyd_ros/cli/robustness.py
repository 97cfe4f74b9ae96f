"""The robustness campaign: every law over the hip joint's operating range (issue 14).

    robustness --output robustness           # the full matrix (docs/robustness.md)
    robustness --subset --duration 4         # the small deterministic subset, short runs

Writes OUTPUT/robustness.md, robustness.csv, robustness_heatmap.png and a per-run cache
OUTPUT/cache/*.json: run the same command again to resume an interrupted campaign.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import os
import shlex
import sys
import time
from pathlib import Path

from circhyd_ros.cli.main import command_parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from circhyd_ros.report.cluster import add_scheduler_argument
    from circhyd_ros.report.comparison import add_engine_argument
    from circhyd_ros.report.robustness import LAWS

    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--output", type=Path, default=Path("robustness"), metavar="DIR",
                        help="directory for the table, the heat map and the cache")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes")
    parser.add_argument("--laws", nargs="+", default=list(LAWS), metavar="LAW",
                        help=f"control laws ({', '.join(LAWS)}); commas also separate")
    parser.add_argument("--subset", action="store_true", help="the small subset the tests run, not the full matrix")
    parser.add_argument("--remedies", action="store_true",
                        help="the remedy study instead: AFSMC with each robust-adaptive remedy on or off "
                             "(OUTPUT/remedies.md)")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds of every run (default: each scenario's own, 40 s; 600 s for drift)")
    parser.add_argument("--drift-duration", type=float, default=600.0, metavar="S",
                        help="simulated seconds of the drift run on the hardest stride")
    parser.add_argument("--from-cache", action="store_true",
                        help="write the tables from the cached runs only (the others marked 'not run')")
    add_engine_argument(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_scheduler_argument(parser)
    args = parser.parse_args(argv)
    args.laws = [law for item in args.laws for law in item.split(",") if law]
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        parser.error("--duration must be a positive number of seconds")
    if not (math.isfinite(args.drift_duration) and args.drift_duration >= 40.0):
        parser.error("--drift-duration must be at least 40 seconds")
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    return args


def main(argv: list[str] | None = None) -> int:
    """Console script ``robustness``."""
    args = parse_args(argv)
    from circhyd_ros.report.cluster import SchedulerError, campaign_executor
    from circhyd_ros.report.robustness import (goal_failures, remedy_markdown, remedy_matrix, run_campaign,
                                               scenario_matrix, write_campaign)

    try:
        if args.remedies:
            scenarios = remedy_matrix(args.duration)
        else:
            scenarios = scenario_matrix(full=not args.subset, laws=args.laws, duration=args.duration,
                                        drift_duration=args.drift_duration)
    except ValueError as exc:
        print(f"robustness: {exc}", file=sys.stderr)
        return 2
    scenarios = [dataclasses.replace(s, engine=args.engine) for s in scenarios]
    progress = None if args.quiet else (lambda line: print(line, flush=True))
    started = time.perf_counter()
    try:
        with campaign_executor(args.scheduler) as executor:
            rows = run_campaign(scenarios, args.output, executor=executor, jobs=args.jobs, progress=progress,
                                run_missing=not args.from_cache)
    except SchedulerError as exc:
        print(f"robustness: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("robustness: interrupted (finished runs are cached; run again to resume)", file=sys.stderr)
        return 130
    except OSError as exc:
        print(f"robustness: cannot write to {args.output}: {exc}", file=sys.stderr)
        return 1
    command = "robustness " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    if args.remedies:
        path = args.output / "remedies.md"
        try:
            path.write_text(f"# Remedy study\n\nProduced by `{command.strip()}`.\n\n" + remedy_markdown(rows))
        except OSError as exc:
            print(f"robustness: cannot write to {args.output}: {exc}", file=sys.stderr)
            return 1
        print(f"robustness: {len(rows)} runs in {time.perf_counter() - started:.1f} s; wrote {path}")
        return 0
    try:
        written = write_campaign(rows, args.output, command.strip())
    except OSError as exc:
        print(f"robustness: cannot write to {args.output}: {exc}", file=sys.stderr)
        return 1
    missed = goal_failures(rows)
    print(f"robustness: {len(rows)} runs in {time.perf_counter() - started:.1f} s; {len(missed)} goal(s) missed; "
          f"wrote {', '.join(str(p) for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
