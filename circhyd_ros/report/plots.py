"""The paper's figures from a run's series (a recording or a pure-core result), with matplotlib.

Figures are built as :class:`matplotlib.figure.Figure` objects without pyplot (no display, no
global state; PNGs are drawn by the Agg canvas), so these functions work in worker processes,
in tests and on machines without a display.

* :func:`tracking_figure` -- desired vs actual angle and the tracking error (Fig. 7).
* :func:`adaptation_figure` -- phi_hat_1..3 and the self-tuned gain k_fs over time (Fig. 8).
* :func:`comparison_figure` -- several runs' trajectories and errors overlaid (Figs. 9, 10).

Every function takes series named as :data:`circhyd_ros.core.closed_loop.SERIES` (angles in
rad; they are drawn in degrees).  The error is e = theta_d - theta with theta the true angle
when the series hold it, else the measured one.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from matplotlib import rc_context
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DEG = 180.0 / math.pi
#: Default figure size (inches) and resolution: 800 x 500 pixel PNGs.
FIGSIZE = (8.0, 5.0)
DPI = 100
#: Agg draws a long line in pieces of this many points: a dense curve (a chattering command)
#: then rasterizes in a bounded buffer instead of one that grows with the curve.
AGG_CHUNK = 10_000
#: Legends right of the axes, where no curve is.
_OUTSIDE = dict(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small", borderaxespad=0.0)
_ANGLES = ("angle", "measured_angle", "x1")
_ANGLE_LABEL = {"angle": "actual", "measured_angle": "actual (measured)", "x1": "actual (filtered x1)"}


class PlotError(ValueError):
    """Series that lack what a figure needs."""


def _new_figure(figsize: Sequence[float] | None, dpi: float | None) -> Figure:
    fig = Figure(figsize=tuple(figsize or FIGSIZE), dpi=dpi or DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _actual(series: Mapping[str, np.ndarray]) -> tuple[str, np.ndarray]:
    for name in _ANGLES:
        if name in series and np.any(np.isfinite(series[name])):
            return name, np.asarray(series[name], dtype=float)
    raise PlotError("the series hold no joint angle (angle, measured_angle or x1)")


def _need(series: Mapping[str, np.ndarray], *names: str) -> None:
    missing = [n for n in names if n not in series]
    if missing:
        raise PlotError(f"the series lack {', '.join(missing)}")


def _finite_limits(ax, *arrays: np.ndarray, margin: float = 0.05) -> None:
    """Y limits from the finite values only (a diverged run's inf must not blank the axes)."""
    values = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays]) if arrays else np.array([])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return
    lo, hi = float(values.min()), float(values.max())
    pad = (hi - lo) * margin or max(abs(hi), 1e-12) * margin
    ax.set_ylim(lo - pad, hi + pad)


def tracking_figure(series: Mapping[str, np.ndarray], title: str | None = None, *,
                    figsize: Sequence[float] | None = None, dpi: float | None = None) -> Figure:
    """Desired vs actual joint angle (a) and the tracking error (b), in degrees, like Fig. 7.

    Axes (a) hold two lines (desired, actual), axes (b) one (the error).
    """
    _need(series, "time", "reference")
    t = np.asarray(series["time"], dtype=float)
    ref = np.asarray(series["reference"], dtype=float) * DEG
    name, angle = _actual(series)
    angle = angle * DEG
    error = ref - angle
    fig = _new_figure(figsize, dpi)
    ax_a, ax_b = fig.subplots(2, 1, sharex=True)
    ax_a.plot(t, ref, color="black", linestyle="--", linewidth=1.0, label="desired")
    ax_a.plot(t, angle, color="tab:red", linewidth=1.0, label=_ANGLE_LABEL[name])
    ax_a.set_ylabel("angle (deg)")
    ax_a.set_title("(a) desired and actual trajectory", fontsize="medium")
    ax_a.legend(**_OUTSIDE)
    _finite_limits(ax_a, ref, angle)
    ax_b.plot(t, error, color="tab:blue", linewidth=0.8, label="error")
    ax_b.legend(**_OUTSIDE)
    ax_b.set_ylabel("error (deg)")
    ax_b.set_xlabel("time (s)")
    ax_b.set_title("(b) tracking error", fontsize="medium")
    _finite_limits(ax_b, error)
    for ax in (ax_a, ax_b):
        ax.grid(True, linewidth=0.3)
    if title:
        fig.suptitle(title)
    return fig


ADAPTATION_PANELS = (
    ("phi_hat_1", r"$\hat\varphi_1$"),
    ("phi_hat_2", r"$\hat\varphi_2$"),
    ("phi_hat_3", r"$\hat\varphi_3$"),
    ("proportional_gain", r"$k_{fs}$ (V s$^2$/rad)"),
)


def adaptation_figure(series: Mapping[str, np.ndarray], title: str | None = None, *,
                      truth: Sequence[float] | None = None,
                      figsize: Sequence[float] | None = None, dpi: float | None = None) -> Figure:
    """Parameter estimates phi_hat_1..3 and the proportional gain k_fs over time, like Fig. 8.

    Four axes (2 x 2), one line each: the scales differ by orders of magnitude.  ``truth``: the
    plant's phi_1, phi_2, phi_3 of (9) (``generalized_parameters``), drawn dashed on the first three.
    """
    _need(series, "time", *(name for name, _ in ADAPTATION_PANELS))
    t = np.asarray(series["time"], dtype=float)
    fig = _new_figure(figsize, dpi)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for ax, (name, label) in zip(axes, ADAPTATION_PANELS):
        values = np.asarray(series[name], dtype=float)
        ax.plot(t, values, color="tab:green" if name == "proportional_gain" else "tab:purple", linewidth=1.0,
                label=name)
        shown = [values]
        index = ADAPTATION_PANELS.index((name, label))
        if truth is not None and index < 3:
            ax.axhline(truth[index], color="black", linestyle="--", linewidth=1.0, label=f"plant phi_{index + 1}")
            shown.append(np.array([truth[index]]))
            ax.legend(fontsize="x-small")
        ax.set_ylabel(label)
        ax.grid(True, linewidth=0.3)
        ax.ticklabel_format(axis="y", style="sci", scilimits=(-3, 3), useOffset=False)
        _finite_limits(ax, *shown)
    for ax in axes[2:]:
        ax.set_xlabel("time (s)")
    fig.suptitle(title or "parameter estimates and self-tuned proportional gain")
    return fig


def comparison_figure(runs: Sequence[tuple[str, Mapping[str, np.ndarray]]], title: str | None = None, *,
                      figsize: Sequence[float] | None = None, dpi: float | None = None) -> Figure:
    """Several runs overlaid, like Figs. 9 and 10: trajectories (a) and tracking errors (b).

    ``runs`` is a list of (label, series).  Axes (a) hold the desired trajectory (of the first
    run) and one actual trajectory per run; axes (b) one error curve per run.
    """
    if not runs:
        raise PlotError("no runs to compare")
    fig = _new_figure(figsize, dpi)
    ax_a, ax_b = fig.subplots(2, 1, sharex=True)
    first = runs[0][1]
    _need(first, "time", "reference")
    ax_a.plot(np.asarray(first["time"], dtype=float), np.asarray(first["reference"], dtype=float) * DEG,
              color="black", linestyle="--", linewidth=1.0, label="desired")
    angles, errors = [np.asarray(first["reference"], dtype=float) * DEG], []
    for label, series in runs:
        _need(series, "time", "reference")
        t = np.asarray(series["time"], dtype=float)
        _, angle = _actual(series)
        angle = angle * DEG
        error = np.asarray(series["reference"], dtype=float) * DEG - angle
        line, = ax_a.plot(t, angle, linewidth=1.0, label=label)
        ax_b.plot(t, error, linewidth=0.8, color=line.get_color(), label=label)
        angles.append(angle)
        errors.append(error)
    ax_a.set_ylabel("angle (deg)")
    ax_a.set_title("(a) desired and actual trajectories", fontsize="medium")
    ax_a.legend(**_OUTSIDE)
    ax_b.set_ylabel("error (deg)")
    ax_b.set_xlabel("time (s)")
    ax_b.set_title("(b) tracking errors", fontsize="medium")
    ax_b.legend(**_OUTSIDE)
    _finite_limits(ax_a, *angles)
    _finite_limits(ax_b, *errors)
    for ax in (ax_a, ax_b):
        ax.grid(True, linewidth=0.3)
    if title:
        fig.suptitle(title)
    return fig


def save_png(fig: Figure, path: str | Path, dpi: float | None = None) -> Path:
    """Write ``fig`` as a PNG of exactly figsize x dpi pixels (default 800 x 500); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(fig)
    with rc_context({"agg.path.chunksize": AGG_CHUNK}):
        fig.savefig(path, format="png", dpi=dpi or fig.dpi, metadata={"Software": None})
    return path
