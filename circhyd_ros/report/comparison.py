"""The paper's controller comparison (Sec. IV-B, Figs. 9 and 10) on the simulated actuator.

Case 1 (no payload) and Case 2 (10 kg) for PID, SMC, ASMC and AFSMC, each with the tuned
defaults of this package and with the paper's Section IV gains (config/paper_gains.yaml): 16
deterministic pure-core runs of :func:`circhyd_ros.core.closed_loop.simulate`, in parallel
processes, tabulated beside what the paper reports.

An unstable run -- the paper's gains on the Table 2 plant are, see config/paper_gains.yaml --
is stopped early by default: once the filtered angle x1 is more than ``abort_error_deg`` (30 deg)
from theta_d, far beyond any tracking error, it is re-run only up to ``ABORT_GRACE_S`` (2 s)
after that instant (the integration of a saturated valve against an end stop needs hundreds of
RK4 sub-steps per sample, so the full 40 s would take minutes per run).  Its row says so, and its
metrics cover the second half of the shortened run.  ``abort_error_deg=None`` runs everything
to the end.

A ``record(result, path)`` hook, if given, is called in the worker process after each run with
the :class:`~circhyd_ros.core.closed_loop.SimulationResult` and ``OUTPUT/runs/<slug>.mcap``;
with ``jobs > 1`` it must be picklable (a module-level function).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..core.control.registry import LAWS
from .formatting import csv_text, json_safe

GAIN_SETS = ("tuned", "paper")
CASES = {1: 0.0, 2: 10.0}
PAPER_GAINS_FILE = "paper_gains.yaml"
#: Stop a run once |theta_d - x1| exceeds this (deg): the actuator no longer tracks.
ABORT_ERROR_DEG = 30.0
#: Simulated time kept after the abort instant, so that the figures show the instability.
ABORT_GRACE_S = 2.0
#: Series a worker sends back for the figures (the record hook gets all of them).
FIGURE_SERIES = ("time", "reference", "angle", "measured_angle", "command")

#: What the paper reports, quoted (Sec. IV-B); None where it does not compare the law.
PAPER_REPORTED: dict[tuple[int, str], str | None] = {
    (1, "pid"): "error in -1.2 deg ~ 1.4 deg",
    (1, "smc"): "error within +-1 deg",
    (1, "afsmc"): "error within +-0.8 deg [a]",
    (1, "asmc"): None,
    (2, "pid"): "error \"significantly increases from -1.2 deg to -1.4 deg\"",
    (2, "smc"): "\"remain almost unchanged\" (no number)",
    (2, "afsmc"): "\"remain almost unchanged\" (no number)",
    (2, "asmc"): None,
}
PAPER_NOTES = (
    "[a] The paper (Sec. IV-B, Case 1) writes \"the tracking errors of SMC and ASMC are well contained "
    "within the range of +-1 deg and +-0.8 deg, respectively\", then calls AFSMC the best; only PID, SMC "
    "and AFSMC are compared in Figs. 9 and 10, so +-0.8 deg is read as AFSMC's.",
    "The paper's ranges are for its own hardware with its gains (k_p = 1.8, k_i = 0.16, k_d = 0.09; "
    "c1 = 38000, c2 = 600, k_s = 3e-5, eta_s = 0.01, Table 3): they stand beside both gain sets here. "
    "ASMC is not in the paper's comparison.",
)


def config_file(name: str) -> Path:
    """A file of the package's config/: the source tree's, else the installed share/ one."""
    here = Path(__file__).resolve().parents[2] / "config" / name
    if here.is_file():
        return here
    try:
        from ament_index_python.packages import get_package_share_directory
        installed = Path(get_package_share_directory("circhyd_ros")) / "config" / name
    except Exception:  # noqa: BLE001 - not installed: report the source-tree path
        return here
    return installed if installed.is_file() else here


#: Engines simulate_guarded runs: the scalar core, or its Numba kernel (core.fast).
ENGINES = ("core", "fast")


def add_engine_argument(parser) -> None:
    """``--engine`` of the campaign tools (compare, robustness, tune): one of :data:`ENGINES`."""
    parser.add_argument("--engine", choices=ENGINES, default="core",
                        help="the scalar core or its Numba kernel (the same figures, ~30x less CPU)")


@dataclass(frozen=True)
class RunSpec:
    """One run of the comparison."""

    case: int
    law: str
    gains: str
    duration: float = 40.0
    params_files: tuple[str, ...] = ()
    engine: str = "core"            # one of ENGINES

    @property
    def payload_kg(self) -> float:
        return CASES[self.case]

    @property
    def slug(self) -> str:
        return f"case{self.case}_{self.law}_{self.gains}"

    @property
    def label(self) -> str:
        return f"{self.law.upper()} ({'paper gains' if self.gains == 'paper' else 'tuned'})"


@dataclass
class RunOutcome:
    """The result of one run: status ('ok', 'unstable', 'diverged', 'failed'), metrics, series."""

    spec: RunSpec
    status: str
    metrics: dict = field(default_factory=dict)
    series: dict | None = None
    wall_s: float = 0.0
    note: str = ""
    stopped_at_s: float | None = None
    recording: str | None = None

    def row(self) -> dict[str, Any]:
        """A flat row for the CSV file."""
        m = self.metrics
        phi = list(m.get("phi_hat_final") or [math.nan] * 3)
        return {
            "case": self.spec.case, "payload_kg": self.spec.payload_kg, "law": self.spec.law,
            "gains": self.spec.gains, "status": self.status, "note": self.note,
            "duration_s": m.get("duration_s", self.spec.duration), "window_start_s": m.get("window_start_s"),
            "max_abs_error_deg": m.get("max_abs_error_deg"), "rms_error_deg": m.get("rms_error_deg"),
            "iae_deg_s": m.get("iae_deg_s"), "rms_u_v": m.get("rms_u_v"), "max_abs_u_v": m.get("max_abs_u_v"),
            "chattering_v_per_step": m.get("chattering_v_per_step"),
            "saturation_percent": None if m.get("saturation_fraction") is None else 100.0 * m["saturation_fraction"],
            "phi_hat_1_final": phi[0], "phi_hat_2_final": phi[1], "phi_hat_3_final": phi[2],
            "k_fs_final": m.get("k_fs_final"), "stopped_at_s": self.stopped_at_s,
            "wall_time_s": round(self.wall_s, 3), "recording": self.recording or "",
            "paper_reported": PAPER_REPORTED.get((self.spec.case, self.spec.law)) or "not compared",
        }


CSV_COLUMNS = tuple(RunOutcome(RunSpec(1, "pid", "tuned"), "ok").row())


def comparison_runs(laws: Iterable[str] = LAWS, gains: Iterable[str] = GAIN_SETS,
                    cases: Iterable[int] = tuple(CASES), duration: float = 40.0,
                    engine: str = "core") -> list[RunSpec]:
    """Every (case, gain set, law) run, Case 1 first, tuned before paper gains, on ``engine``."""
    laws, gains, cases = list(laws), list(gains), list(cases)
    unknown = [law for law in laws if law not in LAWS]
    if unknown:
        raise ValueError(f"unknown controller law(s) {', '.join(unknown)}; choose from {', '.join(LAWS)}")
    bad = [g for g in gains if g not in GAIN_SETS]
    if bad:
        raise ValueError(f"unknown gain set(s) {', '.join(bad)}; choose from {', '.join(GAIN_SETS)}")
    bad_cases = [c for c in cases if c not in CASES]
    if bad_cases:
        raise ValueError(f"unknown case(s) {bad_cases}; choose from {list(CASES)}")
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds (got {duration!r})")
    if engine not in ENGINES:
        raise ValueError(f"unknown engine {engine!r}; choose from {', '.join(ENGINES)}")
    paper = (str(config_file(PAPER_GAINS_FILE)),)
    return [RunSpec(case, law, g, float(duration), paper if g == "paper" else (), engine)
            for case in cases for g in gains for law in laws]


class _Unstable(Exception):
    def __init__(self, time_s: float):
        super().__init__(f"|e| above the abort threshold at t = {time_s:.3f} s")
        self.time_s = time_s


class _Watchdog:
    """A controller wrapper that stops simulate() once |theta_d - x1| exceeds a limit."""

    def __init__(self, inner, limit_rad: float, sample_period: float):
        self._inner, self._limit, self._T, self._k = inner, limit_rad, sample_period, 0

    def update(self, estimate, reference):
        if not abs(reference.angle - estimate.angle) <= self._limit:   # NaN trips too
            raise _Unstable(self._k * self._T)
        self._k += 1
        return self._inner.update(estimate, reference)

    def __getattr__(self, name):
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._inner, name)


def simulate_guarded(config, abort_error_deg: float | None = ABORT_ERROR_DEG, engine: str = "core"):
    """simulate(config), stopped ``ABORT_GRACE_S`` after |theta_d - x1| first exceeds ``abort_error_deg``.

    Returns (result, status, note, stopped_at_s): status 'ok', 'unstable' (stopped) or 'diverged'
    (non-finite error or command).  ``engine`` "fast": the same on
    :func:`~circhyd_ros.core.fast.simulate.simulate_fast` (nonlinear plant only).
    """
    from ..core.closed_loop import simulate
    from ..core.control.registry import make_controller

    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {', '.join(ENGINES)} (got {engine!r})")
    if engine == "fast":
        from ..core.fast.simulate import ErrorLimitExceeded, simulate_fast
        run = simulate_fast
    else:
        run = simulate

    def watched(limit_rad: float):
        """The run, _Unstable once |e| > limit_rad."""
        if engine == "fast":
            try:
                return simulate_fast(config, abort_error=limit_rad)
            except ErrorLimitExceeded as exc:
                raise _Unstable(exc.time_s) from None
        T = config.timing.sample_period
        inner = make_controller(config.law, config.controller_params, T, config.plant.valve_limit)
        return simulate(config, controller=_Watchdog(inner, limit_rad, T))

    status, note, stopped_at = "ok", "", None
    if abort_error_deg is None:
        result = run(config)
    else:
        T = config.timing.sample_period
        try:
            result = watched(math.radians(abort_error_deg))
        except _Unstable as exc:
            stopped_at = min(config.duration, math.ceil((exc.time_s + ABORT_GRACE_S) / T) * T)
            status = "unstable"
            note = f"|e| > {abort_error_deg:g} deg at t = {exc.time_s:.2f} s; stopped at {stopped_at:.2f} s"
            if stopped_at < config.duration:
                config = dataclasses.replace(config, duration=stopped_at)
            result = run(config)
    if status == "ok" and not result.metrics.get("finite", True):
        status, note = "diverged", "non-finite error or command"
    return result, status, note, stopped_at


def run_one(spec: RunSpec, record: Callable | None = None, output_dir: str | Path | None = None,
            abort_error_deg: float | None = ABORT_ERROR_DEG) -> RunOutcome:
    """Simulate one run (never raises: a failure is an outcome with status 'failed')."""
    from ..ros.node_params import experiment_from_files

    started = time.perf_counter()
    outcome = RunOutcome(spec, "ok")
    try:
        config = experiment_from_files(list(spec.params_files), duration=spec.duration, law=spec.law,
                                       payload_kg=spec.payload_kg)
        result, outcome.status, outcome.note, outcome.stopped_at_s = simulate_guarded(config, abort_error_deg,
                                                                                       spec.engine)
        outcome.metrics = dict(result.metrics)
        outcome.metrics["gains"] = spec.gains
        outcome.series = {k: np.asarray(result.series[k]) for k in FIGURE_SERIES if k in result.series}
        if record is not None and output_dir is not None:
            path = Path(output_dir) / "runs" / f"{spec.slug}.mcap"
            path.parent.mkdir(parents=True, exist_ok=True)
            try:
                record(result, path)
                outcome.recording = str(path)
            except Exception as exc:  # noqa: BLE001 - the metrics stand without the recording
                outcome.note = "; ".join(filter(None, [outcome.note, f"recording failed: {exc}"]))
    except Exception as exc:  # noqa: BLE001 - e.g. a non-finite command in the plant: report, go on
        outcome.status = "failed"
        outcome.note = f"{type(exc).__name__}: {exc}"
    outcome.wall_s = time.perf_counter() - started
    return outcome


def _run_job(args) -> RunOutcome:
    return run_one(*args)


def format_progress(done: int, total: int, outcome: RunOutcome, elapsed: float) -> str:
    """'[ 3/16] case 1 afsmc tuned   ok        max|e| 0.084 deg  (2.6 s)  elapsed 12 s, ETA 27 s'."""
    s, m = outcome.spec, outcome.metrics
    err = m.get("max_abs_error_deg")
    what = f"max|e| {err:.3g} deg" if isinstance(err, float) and math.isfinite(err) else "max|e| n/a"
    eta = elapsed / done * (total - done) if done else math.nan
    width = len(str(total))
    return (f"[{done:>{width}}/{total}] case {s.case} {s.law:<5} {s.gains:<5} {outcome.status:<8} {what:<20}"
            f" ({outcome.wall_s:.1f} s)  elapsed {elapsed:.0f} s, ETA {eta:.0f} s"
            + (f"  [{outcome.note}]" if outcome.status != "ok" and outcome.note else ""))


def run_comparison(specs: Sequence[RunSpec], jobs: int | None = None, record: Callable | None = None,
                   output_dir: str | Path | None = None, progress: Callable[[str], None] | None = print,
                   abort_error_deg: float | None = ABORT_ERROR_DEG, executor=None) -> list[RunOutcome]:
    """Run ``specs`` in ``jobs`` processes (default os.cpu_count(); 1 = in this process), or on
    ``executor`` (see :mod:`circhyd_ros.report.executor`).

    ``progress(line)`` gets one line per finished run, with an ETA.  Outcomes come back in the
    order of ``specs``.
    """
    from .executor import run_all

    if record is not None and output_dir is None:
        raise ValueError("a record hook needs an output directory for the recordings")
    work = [(spec, record, None if output_dir is None else str(output_dir), abort_error_deg) for spec in specs]
    started = time.perf_counter()
    done = 0

    def report(i: int, outcome: RunOutcome) -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(format_progress(done, len(specs), outcome, time.perf_counter() - started))

    def failed(i: int, exc: BaseException) -> RunOutcome:
        return RunOutcome(specs[i], "failed", note=f"worker failed: {type(exc).__name__}: {exc}")

    return run_all(_run_job, work, executor=executor, jobs=max(1, int(jobs or os.cpu_count() or 1)),
                   on_done=report, on_error=failed)


# ---------------------------------------------------------------------------------------------
# Output files


def _fmt(value: Any, digits: int = 3) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f"{value:.{digits}g}"
    return str(value)


def comparison_markdown(outcomes: Sequence[RunOutcome], title: str = "Controller comparison") -> str:
    """The comparison table in Markdown, one row per run, the paper's reports beside them."""
    durations = sorted({o.spec.duration for o in outcomes})
    lines = [f"# {title}", "",
             "Pure-core simulation of the nonlinear plant (eqs. 1-8, Table 2), theta_d = 20 deg sin(pi t / 2), "
             f"{', '.join(f'{d:g}' for d in durations)} s per run. Metrics over t >= window (20 s, the paper's "
             "\"after 20 seconds\", for 40 s runs; the second half of shorter ones). e = theta_d - theta with "
             "theta the true joint angle. Case 1: no payload; Case 2: 10 kg at 0.2 m (the paper does not say "
             "where its payload sits).", "",
             "| case | law | gains | status | window (s) | max abs e (deg) | RMS e (deg) | IAE (deg s) | "
             "RMS u (V) | chattering (V/step) | saturated (%) | final phi_hat_1, phi_hat_2, phi_hat_3 | "
             "final k_fs | paper reports |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for o in outcomes:
        m, s = o.metrics, o.spec
        status = o.status if o.status == "ok" or not o.note else f"{o.status}: {o.note}"
        sat = m.get("saturation_fraction")
        phi = m.get("phi_hat_final")
        phi_text = ", ".join(_fmt(float(v), 3) for v in phi) if phi else ""
        paper = PAPER_REPORTED.get((s.case, s.law)) or "not compared"
        window = m.get("window_start_s")
        window_text = f">= {window:.3g}" if isinstance(window, float) else ""
        lines.append(
            f"| {s.case} ({s.payload_kg:g} kg) | {s.law.upper()} | {'paper' if s.gains == 'paper' else 'tuned'} | "
            f"{status.replace('|', chr(92) + '|')} | {window_text} | {_fmt(m.get('max_abs_error_deg'))} | "
            f"{_fmt(m.get('rms_error_deg'))} | {_fmt(m.get('iae_deg_s'))} | {_fmt(m.get('rms_u_v'))} | "
            f"{_fmt(m.get('chattering_v_per_step'))} | {'' if sat is None else _fmt(100.0 * sat)} | "
            f"{phi_text} | {_fmt(m.get('k_fs_final'))} | {paper} |")
    lines += ["", PAPER_NOTES[0], "", PAPER_NOTES[1], ""]
    if any(o.status == "unstable" for o in outcomes):
        lines += [f"Unstable runs were stopped {ABORT_GRACE_S:g} s after |theta_d - x1| first exceeded the "
                  "abort threshold; their metrics cover the second half of the shortened run.", ""]
    lines += ["For PID, k_fs is the proportional gain k_p (V/rad) and phi_hat is not used (0). "
              "For SMC, phi_hat stays at its initial value and k_fs is the fixed k_s.", ""]
    return "\n".join(lines)


def comparison_csv(outcomes: Sequence[RunOutcome]) -> str:
    """One CSV row per run (:data:`CSV_COLUMNS`)."""
    return csv_text((o.row() for o in outcomes), CSV_COLUMNS)



def case_figures(outcomes: Sequence[RunOutcome], gains: str = "tuned") -> dict[int, Any]:
    """Case number -> the overlaid comparison figure of its runs with ``gains``."""
    from .plots import comparison_figure

    figures = {}
    for case in CASES:
        runs = [(o.spec.label, o.series) for o in outcomes
                if o.spec.case == case and o.spec.gains == gains and o.series]
        if runs:
            payload = "no payload" if CASES[case] == 0 else f"{CASES[case]:g} kg payload"
            what = "tuned gains" if gains == "tuned" else "the paper's Section IV gains"
            figures[case] = comparison_figure(runs, title=f"Case {case}: {payload}, {what}")
    return figures


def write_comparison(outcomes: Sequence[RunOutcome], output_dir: str | Path) -> list[Path]:
    """comparison.md, comparison.csv, runs/<slug>.json, case1.png, case2.png (tuned gains) and
    case1_paper_gains.png, case2_paper_gains.png in ``output_dir``; returns the paths written."""
    from .plots import save_png

    out = Path(output_dir)
    (out / "runs").mkdir(parents=True, exist_ok=True)
    written = []
    md = out / "comparison.md"
    md.write_text(comparison_markdown(outcomes))
    written.append(md)
    csv_path = out / "comparison.csv"
    csv_path.write_text(comparison_csv(outcomes))
    written.append(csv_path)
    for o in outcomes:
        path = out / "runs" / f"{o.spec.slug}.json"
        doc = {"case": o.spec.case, "payload_kg": o.spec.payload_kg, "law": o.spec.law, "gains": o.spec.gains,
               "params_files": list(o.spec.params_files), "status": o.status, "note": o.note,
               "stopped_at_s": o.stopped_at_s, "wall_time_s": o.wall_s, "recording": o.recording,
               "paper_reported": PAPER_REPORTED.get((o.spec.case, o.spec.law)), "metrics": o.metrics}
        path.write_text(json.dumps(json_safe(doc), indent=2, sort_keys=True) + "\n")
        written.append(path)
    for gains, suffix in (("tuned", ""), ("paper", "_paper_gains")):
        for case, fig in case_figures(outcomes, gains).items():
            written.append(save_png(fig, out / f"case{case}{suffix}.png"))
    return written
