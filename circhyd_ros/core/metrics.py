"""Tracking and effort figures of a run, as the paper reports them (Sec. IV) and a bit more."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

DEG_PER_RAD = 180.0 / math.pi

#: The figures of :func:`tracking_metrics` as tables print them: key, label, unit.
METRIC_ROWS = (
    ("max_abs_error_deg", "max |e|", "deg"),
    ("rms_error_deg", "RMS e", "deg"),
    ("iae_deg_s", "IAE", "deg*s"),
    ("rms_u_v", "RMS u", "V"),
    ("max_abs_u_v", "max |u|", "V"),
    ("saturation_fraction", "saturated", "fraction"),
    ("chattering_v_per_step", "chattering", "V/step"),
)


def percentiles(values: Sequence[float] | np.ndarray, qs: Sequence[float]) -> list[float]:
    """The ``qs`` percentiles (0-100) of ``values``, interpolated linearly as numpy's default
    method does; NaN for no values.

    One ``numpy.partition`` at the ranks needed: the nodes' once-a-second reports call it between
    two samples of the 1 kHz loop, where every Python layer runs from a cold cache, and
    ``numpy.percentile`` has many (and a slow first call).
    """
    x = np.asarray(values, dtype=float)
    n = x.size
    if n == 0:
        return [math.nan] * len(qs)
    positions = [(n - 1) * q / 100.0 for q in qs]
    below = [min(int(p), n - 1) for p in positions]
    above = [min(i + 1, n - 1) for i in below]
    part = np.partition(x, sorted(set(below + above)))
    return [float(part[i] + (part[j] - part[i]) * (p - i)) for p, i, j in zip(positions, below, above)]


def evaluation_start(duration: float) -> float:
    """Start of the evaluation window: 20 s (the paper's "after 20 seconds"), or half of a shorter run."""
    return 20.0 if duration >= 40.0 else 0.5 * duration


def _window(t: np.ndarray, window_start: float | None) -> tuple[float, np.ndarray]:
    """Start of the evaluation window (default :func:`evaluation_start`) and its sample mask."""
    if t.size == 0:
        raise ValueError("no samples to evaluate")
    duration = float(t[-1] - t[0]) + (float(t[1] - t[0]) if t.size > 1 else 0.0)
    start = evaluation_start(duration) + t[0] if window_start is None else window_start
    mask = t >= start - 1e-9
    if not mask.any():
        raise ValueError(f"no samples after t = {start} s")
    return float(start), mask


def command_metrics(time: Sequence[float], command: Sequence[float], valve_limit: float,
                    window_start: float | None = None) -> dict[str, float]:
    """Effort over t >= ``window_start``: what needs the valve command alone.

    ``saturation_fraction`` counts samples whose command sits at the valve limit;
    ``chattering_v_per_step`` is mean |u_k - u_(k-1)|.
    """
    t, u = np.asarray(time, dtype=float), np.asarray(command, dtype=float)
    if u.shape != t.shape:
        raise ValueError("time and command must have equal length")
    start, mask = _window(t, window_start)
    uw = u[mask]
    return {
        "window_start_s": start,
        "rms_u_v": float(np.sqrt(np.mean(uw ** 2))),
        "max_abs_u_v": float(np.max(np.abs(uw))),
        "saturation_fraction": float(np.mean(np.abs(uw) >= valve_limit * (1.0 - 1e-9))),
        "chattering_v_per_step": float(np.mean(np.abs(np.diff(uw)))) if uw.size > 1 else 0.0,
        "samples": int(uw.size),
    }


def estimate_metrics(time: Sequence[float], measured: Sequence[float], estimate: Sequence[float],
                     window_start: float | None = None) -> dict[str, float]:
    """The filter's angle estimate x1 against the measured angle over t >= ``window_start``:
    RMS and max |theta_measured - x1| (deg), what a recording without ground truth still shows."""
    t = np.asarray(time, dtype=float)
    y, x1 = np.asarray(measured, dtype=float), np.asarray(estimate, dtype=float)
    if not (y.shape == x1.shape == t.shape):
        raise ValueError("time, measured and estimate must have equal length")
    start, mask = _window(t, window_start)
    r = (y - x1)[mask]
    return {"estimate_residual_rms_deg": float(np.sqrt(np.mean(r ** 2)) * DEG_PER_RAD),
            "estimate_residual_max_deg": float(np.max(np.abs(r)) * DEG_PER_RAD)}


def tracking_metrics(time: Sequence[float], reference: Sequence[float], angle: Sequence[float],
                     command: Sequence[float], valve_limit: float,
                     window_start: float | None = None) -> dict[str, float]:
    """Error and effort (:func:`command_metrics`) over t >= ``window_start`` (default
    :func:`evaluation_start`).  Error is e = theta_d - theta with theta the true joint angle."""
    t = np.asarray(time, dtype=float)
    if t.size == 0:
        raise ValueError("no samples to evaluate")
    r, a = np.asarray(reference, dtype=float), np.asarray(angle, dtype=float)
    u = np.asarray(command, dtype=float)
    if not (r.shape == a.shape == u.shape == t.shape):   # before subtracting: no broadcasting
        raise ValueError("time, reference, angle and command must have equal length")
    effort = command_metrics(t, u, valve_limit, window_start)
    mask = t >= effort["window_start_s"] - 1e-9
    ew = (r - a)[mask]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return {
        "window_start_s": effort["window_start_s"],
        "max_abs_error_deg": float(np.max(np.abs(ew)) * DEG_PER_RAD),
        "rms_error_deg": float(np.sqrt(np.mean(ew ** 2)) * DEG_PER_RAD),
        "iae_deg_s": float(np.sum(np.abs(ew)) * dt * DEG_PER_RAD),
        **{k: v for k, v in effort.items() if k != "window_start_s"},
        "finite": bool(np.all(np.isfinite(ew)) and np.all(np.isfinite(u[mask]))),
    }
