"""The figures: curves per axes (inspected on the Figure objects) and valid PNGs of the expected size."""
import struct

import numpy as np
import pytest

from circhyd_ros.report.plots import (PlotError, adaptation_figure, comparison_figure, save_png,
                                      tracking_figure)
from circhyd_ros.report.series import series_from_recording


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    assert data[12:16] == b"IHDR"
    assert data.endswith(b"IEND\xaeB`\x82")
    return struct.unpack(">II", data[16:24])


def curves(ax):
    return [line for line in ax.get_lines() if not line.get_label().startswith("_")]


def test_tracking_figure_from_a_recording(analytic_file, tmp_path):
    fig = tracking_figure(series_from_recording(analytic_file), "AFSMC")
    top, bottom = fig.axes
    assert [line.get_label() for line in curves(top)] == ["desired", "actual"]
    assert len(curves(bottom)) == 1
    np.testing.assert_allclose(curves(bottom)[0].get_ydata()[:3],
                               np.degrees(0.01 + 0.02 * np.sin(2 * np.pi * np.arange(3) * 1e-3)))
    assert top.get_ylabel() == "angle (deg)" and bottom.get_xlabel() == "time (s)"
    path = save_png(fig, tmp_path / "deep" / "tracking.png")
    assert png_size(path) == (800, 500)
    assert path.stat().st_size < 200_000


def test_adaptation_figure_has_one_curve_per_parameter(analytic, tmp_path):
    fig = adaptation_figure(analytic)
    assert len(fig.axes) == 4
    assert [[line.get_label() for line in curves(ax)] for ax in fig.axes] == \
        [["phi_hat_1"], ["phi_hat_2"], ["phi_hat_3"], ["proportional_gain"]]
    np.testing.assert_allclose(curves(fig.axes[3])[0].get_ydata(), analytic["proportional_gain"])
    assert png_size(save_png(fig, tmp_path / "adaptation.png")) == (800, 500)


def test_adaptation_figure_draws_the_plants_phi_dashed(analytic):
    truth = (1.14e-6, 0.371, 4.85e-4)
    fig = adaptation_figure(analytic, truth=truth)
    for ax, value in zip(fig.axes[:3], truth):
        dashed = [line for line in curves(ax) if line.get_linestyle() == "--"]
        assert len(dashed) == 1 and list(dashed[0].get_ydata()) == [value, value]
        assert ax.get_ylim()[0] <= value <= ax.get_ylim()[1]
    assert len(curves(fig.axes[3])) == 1


def test_comparison_figure_overlays_every_run(analytic, tmp_path):
    other = dict(analytic, angle=analytic["angle"] * 0.9)
    runs = [("PID", analytic), ("SMC", other), ("AFSMC", analytic)]
    fig = comparison_figure(runs, "Case 1")
    top, bottom = fig.axes
    assert [line.get_label() for line in curves(top)] == ["desired", "PID", "SMC", "AFSMC"]
    assert [line.get_label() for line in curves(bottom)] == ["PID", "SMC", "AFSMC"]
    # each run's error curve has the colour of its trajectory
    assert [line.get_color() for line in curves(top)[1:]] == [line.get_color() for line in curves(bottom)]
    assert png_size(save_png(fig, tmp_path / "case1.png")) == (800, 500)


def test_size_options(analytic, tmp_path):
    fig = tracking_figure(analytic, figsize=(4, 3), dpi=50)
    assert png_size(save_png(fig, tmp_path / "small.png")) == (200, 150)
    assert png_size(save_png(fig, tmp_path / "big.png", dpi=100)) == (400, 300)


def test_diverged_series_still_draw(analytic, tmp_path):
    bad = dict(analytic)
    bad["angle"] = analytic["angle"].copy()
    bad["angle"][100:200] = np.inf
    bad["angle"][200:300] = np.nan
    bad["phi_hat_1"] = np.full_like(analytic["phi_hat_1"], np.nan)
    for fig in (tracking_figure(bad), adaptation_figure(bad), comparison_figure([("x", bad)])):
        assert png_size(save_png(fig, tmp_path / "bad.png")) == (800, 500)


def test_measured_angle_when_no_true_angle(analytic):
    series = {k: v for k, v in analytic.items() if k != "angle"}
    top = tracking_figure(series).axes[0]
    assert curves(top)[1].get_label() == "actual (measured)"


def test_missing_series_are_named(analytic):
    with pytest.raises(PlotError, match="reference"):
        tracking_figure({"time": analytic["time"], "angle": analytic["angle"]})
    with pytest.raises(PlotError, match="phi_hat_1"):
        adaptation_figure({"time": analytic["time"]})
    with pytest.raises(PlotError, match="no runs"):
        comparison_figure([])


def test_plotted_keeps_every_curves_envelope():
    from circhyd_ros.report.recordings import plotted

    rng = np.random.default_rng(1)
    n = 100_003
    t = np.arange(n) * 1e-3
    series = {"time": t, "reference": np.sin(t), "angle": np.sin(t) + rng.normal(0, 1e-3, n),
              "command": rng.normal(0, 1, n), "phi_hat_1": np.cumsum(rng.normal(0, 1, n))}
    series["command"][12345] = 50.0                         # a spike
    series["angle"][777] = np.nan
    small = plotted(series, buckets=1000)
    assert 2000 <= len(small["time"]) <= 1000 * 2 * 5 + 2000
    assert small["time"][0] == t[0] and small["time"][-1] == t[-1] and np.all(np.diff(small["time"]) > 0)
    for name in ("reference", "angle", "command", "phi_hat_1"):
        assert np.nanmax(small[name]) == np.nanmax(series[name]) and np.nanmin(small[name]) == np.nanmin(series[name])
    error = series["reference"] - series["angle"]
    assert np.nanmax(small["reference"] - small["angle"]) == np.nanmax(error)
    assert plotted({"time": t[:500], "reference": t[:500]}, buckets=1000)["time"].size == 500
