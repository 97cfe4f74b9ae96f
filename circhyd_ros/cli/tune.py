"""Tune a control law's gains with Optuna against a robustness scenario set (worst-case max |e|).

    circhyd tune --law afsmc --trials 50 --output tune_afsmc       # resumable: run again to continue
    circhyd tune --law pid --trials 20 --scheduler tcp://127.0.0.1:8786

Writes OUTPUT/best_gains.yaml (a ROS parameter file for --params-file), trials.csv,
optimization_history.png, param_importances.png, the study OUTPUT/study.db and the run cache
OUTPUT/cache/.  The objective and the search space: docs/tuning.md.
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
    from circhyd_ros.report.comparison import add_engine_argument
    from circhyd_ros.report.cluster import add_scheduler_argument
    from circhyd_ros.report.tuning import OBJECTIVES, SCENARIO_SETS, SEARCH_SPACE

    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--law", choices=list(SEARCH_SPACE), default="afsmc", help="control law to tune")
    parser.add_argument("--trials", type=int, default=50,
                        help="complete trials the study should hold (a re-run adds only the missing ones)")
    parser.add_argument("--output", type=Path, default=Path("tune"), metavar="DIR",
                        help="directory for the study, the parameter file, the table and the plots")
    parser.add_argument("--scenarios", default="subset", metavar="SET|NAME,...",
                        help=f"scenario set ({', '.join(SCENARIO_SETS)}) or robustness scenario names, "
                             "comma separated")
    parser.add_argument("--duration", type=float, default=None,
                        help="simulated seconds of every run (default: each scenario's own, 40 s)")
    parser.add_argument("--objective", choices=list(OBJECTIVES), default="worst",
                        help="worst: the worst scenario cost (deg); goals: the worst ratio of cost to the "
                             "scenario's goal bound (issue 14: absolute goal, 1.1 x the best other law's default)")
    parser.add_argument("--start", type=Path, default=None, metavar="PARAMS_FILE",
                        help="a parameter file (e.g. an earlier study's best_gains.yaml) whose gains are the first "
                             "trial (default: the law's defaults); the search space stays around the defaults")
    parser.add_argument("--seed", type=int, default=0, help="seed of the TPE sampler")
    add_engine_argument(parser)
    parser.add_argument("--storage", default=None, metavar="URL",
                        help="Optuna RDB storage URL (default sqlite:///OUTPUT/study.db), e.g. "
                             "postgresql+psycopg2://USER:PASSWORD@HOST/DB for several machines")
    parser.add_argument("--study-name", default=None, help="study name in the storage (default LAW_tune)")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="parallel processes per trial")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    add_scheduler_argument(parser)
    args = parser.parse_args(argv)
    if args.trials < 1:
        parser.error("--trials must be at least 1")
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    if args.duration is not None and not (math.isfinite(args.duration) and 0.0 < args.duration <= 3600.0):
        parser.error("--duration must be a number of seconds in (0, 3600]")
    return args


def main(argv: list[str] | None = None) -> int:
    """``circhyd tune``."""
    args = parse_args(argv)
    from circhyd_ros.report.cluster import SchedulerError, campaign_executor
    from circhyd_ros.report.tuning import (OBJECTIVES, SCENARIO_SETS, StudyMismatchError, run_study,
                                           starting_gains, tuning_scenarios, write_study)

    names = [] if args.scenarios in SCENARIO_SETS else [n for n in args.scenarios.split(",") if n]
    try:
        scenarios = tuning_scenarios(args.law, args.scenarios if not names else "subset", names, args.duration)
        scenarios = [dataclasses.replace(s, engine=args.engine) for s in scenarios]
        start = None
        if args.start is not None:
            from circhyd_ros.ros.node_params import experiment_from_files

            start = starting_gains(args.law, experiment_from_files([args.start], law=args.law).controller_params)
    except (ValueError, OSError) as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return 2
    progress = None if args.quiet else (lambda line: print(line, flush=True))
    command = "circhyd tune " + " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
    started = time.perf_counter()
    try:
        with campaign_executor(args.scheduler) as executor:
            study = run_study(args.law, scenarios, args.output, trials=args.trials, seed=args.seed,
                              storage=args.storage, study_name=args.study_name, executor=executor,
                              jobs=args.jobs, progress=progress, objective_name=args.objective,
                              start=start)
        written = write_study(study, args.output, command.strip())
    except KeyboardInterrupt:
        print("tune: interrupted (the study and the finished runs are stored; run again to continue)",
              file=sys.stderr)
        return 130
    except (SchedulerError, StudyMismatchError, ValueError) as exc:
        print(f"tune: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        print(f"tune: cannot write to {args.output}: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - e.g. an unreachable or malformed --storage URL
        if type(exc).__module__.split(".")[0] not in ("optuna", "sqlalchemy"):
            raise
        print(f"tune: storage {args.storage or 'sqlite'}: {type(exc).__name__}: {str(exc).splitlines()[0]}",
              file=sys.stderr)
        return 1
    best, first, unit = study.best_trial, study.trials[0], OBJECTIVES[args.objective]
    print(f"tune: {len(study.trials)} trials in {time.perf_counter() - started:.1f} s; best trial {best.number}: "
          f"{best.value:.4g} {unit} (starting gains {first.value:.4g} {unit}); wrote {', '.join(str(p) for p in written)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
