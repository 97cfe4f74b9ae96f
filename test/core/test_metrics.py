"""Tracking metrics on synthetic series with known values."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from circhyd_ros.core.metrics import DEG_PER_RAD, evaluation_start, percentiles, tracking_metrics

DT = 0.01
N = 1000                                  # 10 s: the default window starts at 5 s (sample 500)
TIME = np.arange(N) * DT


def test_evaluation_window():
    assert evaluation_start(40.0) == 20.0 and evaluation_start(100.0) == 20.0
    assert evaluation_start(10.0) == 5.0 and evaluation_start(39.0) == 19.5


def test_constant_error_only_inside_the_window():
    """Error 0.01 rad from 5 s on, 1 rad before (excluded): max = RMS = 0.01 rad in degrees,
    IAE = 500 samples * dt * 0.01 rad."""
    e = np.where(TIME >= 5.0 - 1e-12, 0.01, 1.0)
    angle = np.linspace(-0.3, 0.3, N)
    m = tracking_metrics(TIME, angle + e, angle, np.zeros(N), 10.0)
    assert m["window_start_s"] == pytest.approx(5.0)
    assert m["samples"] == 500
    assert m["max_abs_error_deg"] == pytest.approx(0.01 * DEG_PER_RAD)
    assert m["rms_error_deg"] == pytest.approx(0.01 * DEG_PER_RAD)
    assert m["iae_deg_s"] == pytest.approx(500 * DT * 0.01 * DEG_PER_RAD)
    assert m["finite"] is True


def test_sinusoidal_error():
    """e = A sin(2 pi t), 100 samples per period, 5 whole periods in the window:
    max |e| = A (sampled at the peak), RMS = A / sqrt(2) exactly, and
    sum |sin(2 pi k / 100)| over a period = 2 cot(pi / 100), so IAE = 5 * 2 cot(pi/100) dt A."""
    a = 0.02
    e = a * np.sin(2 * math.pi * TIME)
    m = tracking_metrics(TIME, e, np.zeros(N), np.zeros(N), 10.0)
    assert m["max_abs_error_deg"] == pytest.approx(a * DEG_PER_RAD)
    assert m["rms_error_deg"] == pytest.approx(a / math.sqrt(2) * DEG_PER_RAD, rel=1e-12)
    assert m["iae_deg_s"] == pytest.approx(5 * 2 / math.tan(math.pi / 100) * DT * a * DEG_PER_RAD, rel=1e-9)


def test_command_effort_chattering_and_saturation():
    limit = 2.0
    u = np.where(np.arange(N) % 2 == 0, 1.0, -1.0)                 # alternating: |du| = 2 every step
    m = tracking_metrics(TIME, np.zeros(N), np.zeros(N), u, limit)
    assert m["chattering_v_per_step"] == pytest.approx(2.0)
    assert m["rms_u_v"] == pytest.approx(1.0) and m["max_abs_u_v"] == pytest.approx(1.0)
    assert m["saturation_fraction"] == 0.0
    ramp = 0.001 * np.arange(N)                                     # |du| = 0.001 per step
    assert tracking_metrics(TIME, np.zeros(N), np.zeros(N), ramp, 10.0)["chattering_v_per_step"] == pytest.approx(0.001)
    u = np.zeros(N)
    u[500:650] = limit                                              # 150 of the 500 window samples
    u[650:700] = -limit                                             # and 50 more at the other limit
    u[700:710] = 0.999 * limit                                      # close is not at the limit
    u[0:100] = limit                                                # outside the window
    m = tracking_metrics(TIME, np.zeros(N), np.zeros(N), u, limit)
    assert m["saturation_fraction"] == pytest.approx(200 / 500)
    assert m["max_abs_u_v"] == limit


def test_explicit_window_start():
    e = np.where(TIME >= 8.0 - 1e-12, 0.5, 0.0)
    m = tracking_metrics(TIME, e, np.zeros(N), np.zeros(N), 10.0, window_start=2.0)
    assert m["samples"] == 800
    assert m["rms_error_deg"] == pytest.approx(math.sqrt(200 / 800) * 0.5 * DEG_PER_RAD)


def test_non_finite_values_are_flagged():
    e = np.zeros(N)
    e[900] = math.nan
    assert tracking_metrics(TIME, e, np.zeros(N), np.zeros(N), 10.0)["finite"] is False


def test_bad_series_are_rejected():
    with pytest.raises(ValueError, match="no samples to evaluate"):
        tracking_metrics([], [], [], [], 10.0)
    with pytest.raises(ValueError, match="must have equal length"):
        tracking_metrics(TIME, np.zeros(N), np.zeros(N - 1), np.zeros(N), 10.0)
    with pytest.raises(ValueError, match="must have equal length"):   # no silent broadcasting
        tracking_metrics(TIME, np.zeros(N), [0.0], np.zeros(N), 10.0)
    with pytest.raises(ValueError, match="must have equal length"):
        tracking_metrics(TIME, np.zeros(N), np.zeros(N), np.zeros(3), 10.0)
    with pytest.raises(ValueError, match="no samples after t = 50"):
        tracking_metrics(TIME, np.zeros(N), np.zeros(N), np.zeros(N), 10.0, window_start=50.0)


@given(st.lists(st.integers(-10**12, 10**12), min_size=1, max_size=300),
       st.lists(st.floats(0.0, 100.0), min_size=1, max_size=4))
def test_percentiles_equal_numpys_linear_method(values, qs):
    np.testing.assert_allclose(percentiles(values, qs), np.percentile(np.asarray(values, float), qs),
                               rtol=1e-12, atol=1e-3)


def test_percentiles_of_nothing_are_nan_and_of_an_array_leave_it_alone():
    assert all(math.isnan(v) for v in percentiles([], (50, 99)))
    data = np.array([5, 1, 4, 2, 3], dtype=np.int64)
    assert percentiles(data, (0, 50, 100, 25)) == [1.0, 3.0, 5.0, 2.0]
    assert data.tolist() == [5, 1, 4, 2, 3]                  # partitioned a copy
