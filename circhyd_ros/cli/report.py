"""Metrics and figures of recorded runs: tracking and adaptation plots, several runs compared.

    report runs/case1/run.mcap --output runs/case1
    report a.mcap b.mcap --label AFSMC --label PID --output compared

One recording: OUTPUT/metrics.json, tracking.png, adaptation.png (when the controller
diagnostics were recorded).  Several: the same in OUTPUT/<file stem>/ for each, and
OUTPUT/comparison.md, comparison.csv, comparison.png.  Any recording made by this package works
(lock-step, real time, replayed, re-evaluated), and a rig's (measured_joint_states, joint_states,
valve_command): the metrics it cannot compute are listed with why; ``--reference-params FILE``
(the controller's parameter file) gives it the reference.  A damaged file is an error naming what
could not be read, unless ``--allow-partial``; ``--reevaluated`` shows reevaluate's commands.
Exit status: 0 when every file was reported, 1 when a file could not be read or was damaged
(the others are still reported), 2 for a usage error.
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from circhyd_ros.cli.main import command_parser


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("recordings", nargs="+", type=Path, metavar="RUN.mcap",
                        help="MCAP recordings (or rosbag2 bag directories)")
    parser.add_argument("--output", type=Path, default=Path("report"), metavar="DIR", help="output directory")
    parser.add_argument("--label", action="append", default=None, metavar="NAME",
                        help="name of each recording in tables and legends (repeat once per recording)")
    parser.add_argument("--namespace", default=None, help="namespace of the topics (default: the only one)")
    parser.add_argument("--reevaluated", action="store_true",
                        help="use the commands and estimates reevaluate added (<ns>/reevaluated/...)")
    parser.add_argument("--allow-partial", action="store_true",
                        help="report a truncated or damaged recording from what is readable (exit 0)")
    parser.add_argument("--valve-limit", type=float, default=None, metavar="V",
                        help="valve limit for the saturation count (default: the recorded plant.valve_limit)")
    parser.add_argument("--window-start", type=float, default=None, metavar="S",
                        help="evaluate t >= S (default 20 s, or the second half of a run shorter than 40 s)")
    parser.add_argument("--reference-params", type=Path, default=None, metavar="FILE",
                        help="the controller's parameter file: its reference.* is theta_d for recordings "
                             "without a reference (sampled from the first joint_states, as the controller does)")
    args = parser.parse_args(argv)
    if args.label is not None and len(args.label) != len(args.recordings):
        parser.error(f"--label given {len(args.label)} times for {len(args.recordings)} recordings")
    if args.valve_limit is not None and not (math.isfinite(args.valve_limit) and args.valve_limit > 0):
        parser.error("--valve-limit must be a positive number of volts")
    if args.window_start is not None and not math.isfinite(args.window_start):
        parser.error("--window-start must be a number of seconds")
    return args


def _reference(path: Path):
    """The controller's trajectory from its parameter file; None and a line on stderr if unusable."""
    from circhyd_ros.core.params import ParameterError
    from circhyd_ros.core.reference import trajectory_from_params
    from circhyd_ros.ros.node_params import load_node_groups

    try:
        return trajectory_from_params(load_node_groups([path], "controller")["reference"])
    except (OSError, ParameterError, ValueError) as exc:
        print(f"report: error: --reference-params {path}: {exc}", file=sys.stderr)
        return None


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    reference = _reference(args.reference_params) if args.reference_params is not None else None
    if args.reference_params is not None and reference is None:
        return 2
    from circhyd_ros.report.recordings import (_unique_dirs, format_metrics, report_recording,
                                               write_comparison)
    from circhyd_ros.report.series import PartialRecordingError

    paths = list(args.recordings)
    several = len(paths) > 1
    dirs = [args.output / d for d in _unique_dirs(paths)] if several else [args.output]
    reports, failed = [], 0
    for i, (path, out) in enumerate(zip(paths, dirs)):
        label = args.label[i] if args.label else (out.name if several else None)
        try:
            report = report_recording(path, out, label=label, namespace=args.namespace,
                                      valve_limit_v=args.valve_limit, window_start=args.window_start,
                                      reevaluated=args.reevaluated, allow_partial=args.allow_partial,
                                      reference=reference)
        except OSError as exc:
            print(f"report: cannot write to {out}: {exc}", file=sys.stderr)
            return 1
        except ValueError as exc:   # RecordingError, PlotError, no samples in the window
            text = str(exc)
            if isinstance(exc, PartialRecordingError):
                text += " (--allow-partial reports what was readable)"
            print(f"report: error: {text if str(path) in text else f'{path}: {text}'}", file=sys.stderr)
            failed += 1
            continue
        except Exception as exc:  # noqa: BLE001 - whatever a damaged file provokes: a message, not a traceback
            print(f"report: error: {path}: {type(exc).__name__}: {exc}", file=sys.stderr)
            failed += 1
            continue
        for note in report.series.notes:
            print(f"report: warning: {note}", file=sys.stderr)
        print(format_metrics(report))
        for name in report.files.values():
            print(f"wrote {name}")
        reports.append(report)
    if several and len(reports) > 1:
        try:
            for path in write_comparison(reports, args.output).values():
                print(f"wrote {path}")
        except OSError as exc:
            print(f"report: cannot write to {args.output}: {exc}", file=sys.stderr)
            return 1
    if failed:
        print(f"report: {failed} of {len(paths)} recording(s) could not be read", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
