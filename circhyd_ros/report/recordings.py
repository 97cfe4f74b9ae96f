"""Metrics, figures and comparison tables from recordings (what ``report`` and ``run_experiment`` write).

* :func:`run_figures` -- ``tracking.png`` and ``adaptation.png`` of one run, from its recording
  (or from a series dict such as ``SimulationResult.series``).
* :func:`report_recordings` -- metrics and figures of each recording and, for several, a
  comparison table and an overlaid figure.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..core.metrics import METRIC_ROWS
from .formatting import csv_text, json_safe

from .plots import adaptation_figure, comparison_figure, save_png, tracking_figure
from ..core.reference import Trajectory
from .series import Recording, RecordingError, recording_metrics, series_from_recording, with_reference

ADAPTATION_SERIES = ("phi_hat_1", "phi_hat_2", "phi_hat_3", "proportional_gain")
#: Stretches a long run is cut into for its figures (see :func:`plotted`).
PLOT_BUCKETS = 4000
#: Stretches whose extrema :func:`plotted` finds at once.
_EXTREMA_ROWS = 256
#: The series a report uses (metrics, tracking.png, adaptation.png): read only these.
REPORT_SERIES = ("reference", "angle", "measured_angle", "x1", "command") + ADAPTATION_SERIES
CSV_COLUMNS = ("label", "file", "controller", "angle_source", "duration_s", "window_start_s", "samples",
               "samples_missing", "max_abs_error_deg", "rms_error_deg", "iae_deg_s", "rms_u_v", "max_abs_u_v",
               "chattering_v_per_step", "saturation_percent", "phi_hat_1_final", "phi_hat_2_final",
               "phi_hat_3_final", "k_fs_final", "truncated", "notes")


def has_adaptation(series: Mapping[str, Any]) -> bool:
    """Whether the series hold phi_hat_1..3 and k_fs (a recording with controller/diagnostics)."""
    return all(name in series and np.any(~np.isnan(np.asarray(series[name], dtype=float)))
               for name in ADAPTATION_SERIES)


def run_figures(source: str | Path | Mapping[str, Any], output_dir: str | Path, *, namespace: str | None = None,
                title: str | None = None, reevaluated: bool = False, allow_partial: bool = False,
                phi_true: Sequence[float] | None = None) -> dict[str, Path]:
    """Write ``tracking.png`` (Fig. 7) and ``adaptation.png`` (Fig. 8) of one run into ``output_dir``.

    ``source`` is a recording (path to an MCAP file) or series named as closed_loop.SERIES.
    ``adaptation.png`` is skipped when the controller diagnostics were not recorded.  Returns
    {"tracking": path, "adaptation": path} for the files written.  Raises RecordingError for an
    unreadable recording (PartialRecordingError for a damaged one, unless ``allow_partial``).
    ``reevaluated`` draws reevaluate's commands and estimates.  ``phi_true``: the plant's phi of
    (9), dashed in ``adaptation.png``.
    """
    series = (series_from_recording(source, namespace, reevaluated, allow_partial=allow_partial,
                                    series=REPORT_SERIES) if isinstance(source, (str, Path)) else source)
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    if title is None:
        title = _title(series)
    series = plotted(series)
    written = {}
    if "reference" in series:   # without one (a rig's recording, no --reference-params) there is no error to draw
        written["tracking"] = save_png(tracking_figure(series, title), out / "tracking.png")
    if has_adaptation(series):
        written["adaptation"] = save_png(adaptation_figure(series, title and f"{title}\nparameter estimates "
                                                                             f"and proportional gain",
                                                            truth=phi_true),
                                         out / "adaptation.png")
    return written


def plotted(series: Mapping[str, Any], buckets: int = PLOT_BUCKETS) -> Mapping[str, Any]:
    """``series`` with a few points per pixel column: a run longer than ``2 buckets`` samples is
    cut into ``buckets`` equal stretches, of which only the first and last sample and those where
    a plotted series (or the tracking error) has its minimum or maximum are kept, so that every
    curve's envelope is drawn as with all the samples, in a fraction of the memory."""
    n = len(series["time"])
    if n <= 2 * buckets:
        return series
    width = -(-n // buckets)
    rows = -(-n // width)
    keep = np.zeros(rows * width, dtype=bool)
    keep[::width] = True
    keep[width - 1::width] = True
    keep[n - 1] = True
    angle = next((series[a] for a in ("angle", "measured_angle", "x1") if a in series), None)
    curves = [np.asarray(series[k], dtype=float) for k in REPORT_SERIES if k in series]
    reference = np.asarray(series["reference"], dtype=float) if angle is not None and "reference" in series else None
    step = _EXTREMA_ROWS * width        # a few stretches at a time: the scratch arrays stay small
    for lo in range(0, n, step):
        hi = min(lo + step, n)
        pieces = [values[lo:hi] for values in curves]
        if reference is not None:
            pieces.append(reference[lo:hi] - np.asarray(angle[lo:hi], dtype=float))
        span = -(-(hi - lo) // width) * width
        for values in pieces:
            for pick, fill in ((np.argmin, np.inf), (np.argmax, -np.inf)):
                padded = np.full(span, fill)
                padded[:hi - lo] = np.where(np.isnan(values), fill, values)      # NaN is neither extreme
                keep[lo + np.arange(span // width) * width + pick(padded.reshape(-1, width), axis=1)] = True
    keep = keep[:n]
    reduced = {k: (v[keep] if isinstance(v, np.ndarray) and v.shape == (n,) else v) for k, v in series.items()}
    return reduced


def _title(series: Mapping[str, Any]) -> str | None:
    run = getattr(series, "run", None) or {}
    law = run.get("law") or run.get("controller")
    parts = [str(law).upper()] if law else []
    payload = run.get("payload_kg")
    if payload is not None:
        parts.append(f"payload {payload} kg")
    path = getattr(series, "path", None)
    if path is not None and str(path) not in ("", "."):
        parts.append(Path(path).name)
    return ", ".join(parts) or None


@dataclass
class RecordingReport:
    """One recording's metrics and the files written for it."""

    path: Path
    label: str
    series: Recording
    metrics: dict
    files: dict[str, Path] = field(default_factory=dict)

    def row(self) -> dict[str, Any]:
        m = self.metrics
        phi = list(m.get("phi_hat_final") or [math.nan] * 3)
        return {"label": self.label, "file": str(self.path), "controller": m.get("controller", ""),
                "angle_source": m.get("angle_source"), "duration_s": m.get("duration_s"),
                "window_start_s": m.get("window_start_s"), "samples": m.get("samples"),
                "samples_missing": m.get("samples_missing"), "max_abs_error_deg": m.get("max_abs_error_deg"),
                "rms_error_deg": m.get("rms_error_deg"), "iae_deg_s": m.get("iae_deg_s"),
                "rms_u_v": m.get("rms_u_v"), "max_abs_u_v": m.get("max_abs_u_v"),
                "chattering_v_per_step": m.get("chattering_v_per_step"),
                "saturation_percent": 100.0 * m.get("saturation_fraction", math.nan), "phi_hat_1_final": phi[0],
                "phi_hat_2_final": phi[1], "phi_hat_3_final": phi[2], "k_fs_final": m.get("k_fs_final"),
                "truncated": self.series.truncated, "notes": "; ".join(self.series.notes)}


def format_metrics(report: RecordingReport) -> str:
    """The metrics of one recording as an aligned text table."""
    m = report.metrics
    head = (f"{report.label}: {m.get('duration_s', math.nan):g} s, metrics over t >= {m['window_start_s']:g} s "
            f"({m['samples']} samples, angle from {m['angle_source'] or 'nowhere'})")
    lines = [head, "-" * len(head)]
    why: dict[str, list[str]] = {}
    for key, label, unit in METRIC_ROWS:
        lines.append(f"{label:<12} {m[key]:>12.5g}  {unit}" if key in m else f"{label:<12} {'--':>12}")
        if key not in m:
            why.setdefault((m.get("not_computed") or {}).get(key, "not recorded"), []).append(label)
    for key, label in (("estimate_residual_rms_deg", "RMS y - x1"), ("estimate_residual_max_deg", "max |y - x1|")):
        if key in m:
            lines.append(f"{label:<12} {m[key]:>12.5g}  deg")
    lines += [f"not computed ({', '.join(labels)}): {reason}" for reason, labels in why.items()]
    if "phi_hat_final" in m:
        lines.append(f"{'phi_hat end':<12} [{', '.join(f'{v:.4g}' for v in m['phi_hat_final'])}]")
    if "k_fs_final" in m:
        lines.append(f"{'k_fs end':<12} {m['k_fs_final']:>12.5g}")
    return "\n".join(lines)


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.3g}" if math.isfinite(value) else str(value)
    return str(value)


def comparison_table(reports: Sequence[RecordingReport]) -> str:
    """Markdown table of several recordings' metrics."""
    lines = ["| run | controller | window (s) | max abs e (deg) | RMS e (deg) | IAE (deg s) | RMS u (V) | "
             "chattering (V/step) | saturated (%) | final phi_hat_1, phi_hat_2, phi_hat_3 | final k_fs | notes |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in reports:
        m = r.metrics
        phi = m.get("phi_hat_final")
        notes = "; ".join((["truncated"] if r.series.truncated else [])
                          + ([f"{m['samples_missing']} samples missing"] if m.get("samples_missing") else [])
                          + ([f"angle: {m['angle_source']}"] if m.get("angle_source") != "angle" else []))
        lines.append(f"| {r.label} | {m.get('controller', '')} | >= {m['window_start_s']:.3g} | "
                     f"{_fmt(m.get('max_abs_error_deg'))} | {_fmt(m.get('rms_error_deg'))} | "
                     f"{_fmt(m.get('iae_deg_s'))} | {_fmt(m.get('rms_u_v'))} | {_fmt(m.get('chattering_v_per_step'))} | "
                     f"{_fmt(100.0 * m.get('saturation_fraction', math.nan))} | "
                     f"{', '.join(_fmt(float(v)) for v in phi) if phi else ''} | {_fmt(m.get('k_fs_final'))} | "
                     f"{notes} |")
    return "\n".join(lines) + "\n"


def comparison_csv(reports: Sequence[RecordingReport]) -> str:
    return csv_text((r.row() for r in reports), CSV_COLUMNS)



def _unique_dirs(paths: Sequence[Path]) -> list[str]:
    names, seen = [], {}
    for p in paths:
        stem = p.stem if p.suffix else p.name
        seen[stem] = seen.get(stem, 0) + 1
        names.append(stem if seen[stem] == 1 else f"{stem}_{seen[stem]}")
    return names


def report_recording(path: str | Path, output_dir: str | Path, *, label: str | None = None,
                     namespace: str | None = None, valve_limit_v: float | None = None,
                     window_start: float | None = None, reevaluated: bool = False,
                     allow_partial: bool = False, reference: Trajectory | None = None) -> RecordingReport:
    """Metrics (metrics.json) and figures of one recording in ``output_dir`` (a damaged one
    only with ``allow_partial``: metrics.json then lists the damage); ``reference`` the
    controller's theta_d for a recording without one (:func:`~.series.with_reference`)."""
    path = Path(path)
    series = series_from_recording(path, namespace, reevaluated, allow_partial=allow_partial, series=REPORT_SERIES)
    if reference is not None:
        series = with_reference(series, reference)
    metrics = recording_metrics(series, valve_limit_v, window_start)
    metrics["file"] = str(path)
    metrics["truncated"] = series.truncated
    metrics["damage"] = list(series.damage)
    metrics["notes"] = list(series.notes)
    metrics["reevaluated"] = reevaluated
    report = RecordingReport(path, label or path.stem, series, metrics)
    out = Path(output_dir)
    report.files = run_figures(series, out, title=f"{report.label}" if label else None)
    metrics_path = out / "metrics.json"
    metrics_path.write_text(json.dumps(json_safe(metrics), indent=2, sort_keys=True) + "\n")
    report.files["metrics"] = metrics_path
    return report


def write_comparison(reports: Sequence[RecordingReport], output_dir: str | Path) -> dict[str, Path]:
    """comparison.md, comparison.csv and (when every one has a reference) comparison.png of several recordings."""
    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    md = out / "comparison.md"
    md.write_text("# Recordings compared\n\n" + comparison_table(reports))
    csv_path = out / "comparison.csv"
    csv_path.write_text(comparison_csv(reports))
    written = {"markdown": md, "csv": csv_path}
    if all("reference" in r.series for r in reports):   # the figure overlays tracking errors
        written["figure"] = save_png(comparison_figure([(r.label, r.series) for r in reports],
                                                       title="Recordings compared"), out / "comparison.png")
    return written


def report_recordings(paths: Sequence[str | Path], output_dir: str | Path, *, labels: Sequence[str] | None = None,
                      namespace: str | None = None, valve_limit_v: float | None = None,
                      window_start: float | None = None, reevaluated: bool = False,
                      allow_partial: bool = False) -> tuple[list[RecordingReport], dict[str, Path]]:
    """Report every recording (one: into ``output_dir``; several: into ``output_dir/<stem>/`` and a
    comparison in ``output_dir``).  Raises RecordingError at the first unusable file."""
    paths = [Path(p) for p in paths]
    if labels is not None and len(labels) != len(paths):
        raise ValueError(f"{len(labels)} labels for {len(paths)} recordings")
    out = Path(output_dir)
    dirs = [out] if len(paths) == 1 else [out / d for d in _unique_dirs(paths)]
    reports = [report_recording(p, d, label=None if labels is None else labels[i], namespace=namespace,
                                valve_limit_v=valve_limit_v, window_start=window_start, reevaluated=reevaluated,
                                allow_partial=allow_partial)
               for i, (p, d) in enumerate(zip(paths, dirs))]
    extra = write_comparison(reports, out) if len(reports) > 1 else {}
    return reports, extra


__all__ = ["RecordingError", "RecordingReport", "comparison_table", "format_metrics", "has_adaptation",
           "report_recording", "report_recordings", "run_figures", "write_comparison"]
