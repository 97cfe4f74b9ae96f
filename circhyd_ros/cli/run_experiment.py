"""Run one closed-loop experiment of the circular hydraulic actuator; print and save its metrics.

    circhyd run --controller afsmc --payload-kg 10 --duration 40 --output runs/case2

``--engine core`` runs the pure-core simulation (``--engine fast``: the same on the Numba kernel of
circhyd_ros.core.fast, nonlinear plant only); ``--engine ros`` runs the plant, filter and
controller nodes in one process (lock-step by default, ``--realtime`` for wall clock).  Both take
the parameter files' physical, sensor, filter, timing, reference and controller values; the ROS
engine hands the files to the nodes as ``ros2 run ... --params-file`` does (so the node-only
parameters, watchdog timeouts, ``clock_period``, ``joint_name``..., apply too) and sets what the
command line decides (law, payload, seed, lock-step) as parameter overrides.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from circhyd_ros.cli.main import command_parser, command_prog
from circhyd_ros.core.closed_loop import SimulationResult, simulate
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.metrics import METRIC_ROWS
from circhyd_ros.core.params import ParameterError
from circhyd_ros.ros.node_params import experiment_from_files
from circhyd_ros.topics import normalize_namespace

#: Longest run, in simulated seconds. The run holds its time series in memory, about 1.3 MB per
#: simulated second (an hour: about 5 GB).
MAX_DURATION = 3600.0
PROG = command_prog(__name__)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = command_parser(__name__, __doc__, formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--controller", choices=sorted(LAWS), default=None,
                        help="control law (default: the params file's, else afsmc)")
    parser.add_argument("--payload-kg", type=float, default=None, help="payload mass (Case 2: 10)")
    parser.add_argument("--duration", type=float, default=40.0,
                        help=f"simulated seconds, at most {MAX_DURATION:g} and at least one sample")
    parser.add_argument("--params-file", action="append", default=[], metavar="YAML",
                        help="ROS parameter file (repeatable, later files win); a bare name such as "
                        "paper_gains.yaml is also looked up in the package's share/circhyd_ros/config")
    parser.add_argument("--output", type=Path, default=None, metavar="DIR",
                        help="write metrics.json (and the time series) here")
    parser.add_argument("--seed", type=int, default=None, help="sensor noise seed")
    parser.add_argument("--engine", choices=("core", "fast", "ros"), default="core",
                        help="pure-core simulation, the same compiled with Numba (fast, nonlinear plant only), "
                        "or the ROS graph in one process")
    parser.add_argument("--realtime", action="store_true", help="ROS engine: wall-clock 1 kHz, not lock-step")
    parser.add_argument("--plant-model", choices=("nonlinear", "reduced"), default="nonlinear",
                        help="nonlinear plant (1)-(8) or the reduced model (9)")
    parser.add_argument("--compression", choices=("none", "zstd", "lz4"), default="zstd",
                        help="chunk compression of DIR/run.mcap")
    parser.add_argument("--namespace", default=None, metavar="NS",
                        help="ROS engine: namespace of the nodes and topics, e.g. /left_hip (default: none, "
                        "the standalone graph's names; concurrent runs need distinct ROS_DOMAIN_IDs or namespaces)")
    parser.add_argument("--quiet", action="store_true", help="no progress lines")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.duration) and 0.0 < args.duration <= MAX_DURATION):
        parser.error(f"--duration must be a number of seconds in (0, {MAX_DURATION:g}] (got {args.duration:g})")
    if args.payload_kg is not None and not (math.isfinite(args.payload_kg) and args.payload_kg >= 0):
        parser.error("--payload-kg must be a non-negative number")
    if args.realtime and args.engine != "ros":
        parser.error("--realtime needs --engine ros")
    if args.namespace is not None:
        if args.engine != "ros":
            parser.error("--namespace needs --engine ros")
        try:
            args.namespace = normalize_namespace(args.namespace)
        except ValueError as exc:
            parser.error(f"--namespace: {exc}")
    if args.engine == "fast" and args.plant_model != "nonlinear":
        parser.error("--engine fast simulates the nonlinear plant only: use --engine core for --plant-model reduced")
    if args.engine == "ros" and args.plant_model != "nonlinear":
        parser.error("--engine ros simulates the nonlinear plant only: use --engine core for --plant-model reduced")
    return args


class Progress:
    """A line every ~10 % with the simulated time and an ETA, on stderr."""

    def __init__(self, label: str, enabled: bool = True):
        self.label, self.enabled = label, enabled
        self.start = time.perf_counter()
        self.next_mark = 0.1

    def __call__(self, fraction: float) -> None:
        if not self.enabled or fraction + 1e-9 < self.next_mark:
            return
        self.next_mark = math.floor(fraction * 10 + 1e-9) / 10 + 0.1
        elapsed = time.perf_counter() - self.start
        eta = elapsed * (1.0 - fraction) / max(fraction, 1e-9)
        print(f"[{self.label}] {fraction * 100:5.1f} %  elapsed {elapsed:5.1f} s  eta {eta:5.1f} s",
              file=sys.stderr, flush=True)


def format_table(metrics: dict) -> str:
    """The metrics as an aligned text table."""
    head = (f"controller {metrics['controller']}, payload {metrics['payload_kg']:g} kg, "
            f"{metrics['duration_s']:g} s, metrics over t >= {metrics['window_start_s']:g} s")
    lines = [head, "-" * len(head)]
    for key, label, unit in METRIC_ROWS:
        lines.append(f"{label:<12} {metrics[key]:>12.5g}  {unit}")
    phi = ", ".join(f"{v:.4g}" for v in metrics["phi_hat_final"])
    lines.append(f"{'phi_hat end':<12} [{phi}]")
    return "\n".join(lines)


def write_outputs(result: SimulationResult, directory: Path) -> list[Path]:
    """metrics.json and timeseries.npz in ``directory``."""
    import numpy as np

    metrics_path = directory / "metrics.json"
    metrics_path.write_text(json.dumps(result.metrics, indent=2, sort_keys=True) + "\n")
    series_path = directory / "timeseries.npz"
    np.savez_compressed(series_path, **result.series)
    return [metrics_path, series_path]


def resolve_params_file(name: str) -> Path:
    """``name`` as given if it exists, else the installed config file of that name."""
    path = Path(name)
    if path.exists() or path.parent != Path("."):
        return path
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        installed = Path(get_package_share_directory("circhyd_ros")) / "config" / name
    except (ImportError, PackageNotFoundError, LookupError, ValueError):
        return path
    return installed if installed.exists() else path


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    paths = [resolve_params_file(f) for f in args.params_file]
    try:
        config = experiment_from_files(paths, duration=args.duration, law=args.controller, payload_kg=args.payload_kg,
                                       seed=args.seed, plant_model=args.plant_model)
    except (ParameterError, ValueError) as exc:
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    if config.samples < 1:
        print(f"{PROG}: --duration {args.duration:g} s is shorter than one sample "
              f"({config.timing.sample_period:g} s)", file=sys.stderr)
        return 2
    if args.output is not None:
        try:
            args.output.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            print(f"{PROG}: cannot write to {args.output}: {exc}", file=sys.stderr)
            return 1
    label = f"{config.law} {args.engine}"
    progress = Progress(label, enabled=not args.quiet)
    started = time.perf_counter()
    from circhyd_ros.bag import BagError
    try:
        if args.engine in ("core", "fast"):
            if args.engine == "fast":
                from circhyd_ros.core.fast.simulate import simulate_fast as run
            else:
                run = simulate
            result = run(config, progress=progress)
            if args.output is not None:
                from circhyd_ros.ros.graph import recording_summary
                from circhyd_ros.ros.series_recording import RUN_FILE, write_series_recording
                summary = write_series_recording(result, args.output / RUN_FILE, compression=args.compression)
                result.metrics["recording"] = recording_summary(summary)
        else:
            from circhyd_ros.ros.graph import run_graph
            result = run_graph(config, realtime=args.realtime, progress=progress, record_dir=args.output,
                               compression=args.compression, params_files=paths, namespace=args.namespace)
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
    except MemoryError:
        print(f"{PROG}: out of memory for a {config.duration:g} s run", file=sys.stderr)
        return 1
    except BagError as exc:
        print(f"{PROG}: recording failed: {exc}", file=sys.stderr)
        return 1
    except ParameterError as exc:         # node parameters the graph cannot honour (joint names)
        print(f"{PROG}: {exc}", file=sys.stderr)
        return 2
    wall = time.perf_counter() - started
    result.metrics["engine"] = args.engine + (" realtime" if args.realtime else "")
    result.metrics["wall_time_s"] = wall
    print(format_table(result.metrics))
    print(f"({config.samples} samples in {wall:.1f} s wall time, {config.duration / wall:.1f}x real time)")
    if args.output is not None:
        try:
            if "recording" in result.metrics:
                rec = result.metrics["recording"]
                print(f"wrote {rec['path']} ({rec['messages']} messages, {rec['bytes'] / 1e6:.1f} MB)")
            for path in write_outputs(result, args.output):
                print(f"wrote {path}")
            if "recording" in result.metrics:
                from circhyd_ros.report.recordings import run_figures
                figures = run_figures(Path(result.metrics["recording"]["path"]), args.output,
                                      phi_true=result.metrics.get("phi_true"))
                for path in figures.values():
                    print(f"wrote {path}")
        except OSError as exc:
            print(f"{PROG}: cannot write to {args.output}: {exc}", file=sys.stderr)
            return 1
    if not result.metrics["finite"]:
        print(f"{PROG}: the run diverged (non-finite values)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
