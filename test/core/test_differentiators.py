"""The state estimators of Sec. III-A: tracking filter and Levant differentiator."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from circhyd_ros.core.differentiators import (LevantDifferentiator, StateEstimate, TrackingFilter,
                                              make_differentiator, tracking_filter_gains)
from circhyd_ros.core.params import FilterParameters, SensorParameters
from circhyd_ros.core.reference import SumOfSines
from circhyd_ros.core.sensor import AngleSensor

T = 1.0e-3
A_PAPER, W_PAPER = 20.0 * math.pi / 180.0, math.pi / 2.0      # 20 deg sin(pi t / 2)
PAPER = SumOfSines([A_PAPER], [0.25], [0.0])


def tracking(bandwidth_hz=40.0, sample_period=T):
    return TrackingFilter(sample_period, FilterParameters(method="tracking", bandwidth_hz=bandwidth_hz))


def levant(lipschitz=30.0, substeps=10):
    return LevantDifferentiator(T, FilterParameters(method="levant", levant_lipschitz=lipschitz,
                                                    levant_substeps=substeps))


def error_matrix(T_, bandwidth_hz):
    K = np.array(tracking_filter_gains(T_, bandwidth_hz))
    F = np.array([[1.0, T_, 0.5 * T_ * T_], [0.0, 1.0, T_], [0.0, 0.0, 1.0]])
    return (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ F, K, F


def run(est, signal, n, measure=None):
    out = []
    for k in range(n):
        r = signal.sample(k * T)
        e = est.update(measure(r.angle) if measure else r.angle)
        out.append((e.angle - r.angle, e.velocity - r.velocity, e.acceleration - r.acceleration))
    return np.array(out)


# --- tracking filter -----------------------------------------------------------------------
@pytest.mark.parametrize("T_, f", [(1e-3, 40.0), (1e-3, 5.0), (1e-4, 100.0), (1e-3, 150.0), (2e-3, 10.0)])
def test_tracking_filter_error_poles_are_a_triple_exp_minus_2_pi_f_t(T_, f):
    """The characteristic polynomial of (I - K H) F is (z - p)^3, p = exp(-2 pi f T):
    trace 3p, sum of principal 2x2 minors 3p^2, determinant p^3, and (M - p I)^3 = 0."""
    M, _, _ = error_matrix(T_, f)
    p = math.exp(-2.0 * math.pi * f * T_)
    minors = sum(np.linalg.det(M[np.ix_(idx, idx)]) for idx in ([0, 1], [0, 2], [1, 2]))
    assert np.trace(M) == pytest.approx(3 * p, rel=1e-9)
    assert minors == pytest.approx(3 * p * p, rel=1e-8)
    assert np.linalg.det(M) == pytest.approx(p ** 3, rel=1e-7)
    N = M - p * np.eye(3)
    assert np.max(np.abs(N @ N @ N)) < 1e-9 * np.max(np.abs(M)) ** 3


def test_tracking_filter_implements_predict_correct_with_those_gains():
    """After the first sample the filter state follows z_k = M z_(k-1) + K y_k."""
    M, K, _ = error_matrix(T, 40.0)
    f = tracking()
    rng = np.random.default_rng(3)
    ys = rng.normal(size=30)
    z = np.array([ys[0], 0.0, 0.0])
    e = f.update(ys[0])
    assert (e.angle, e.velocity, e.acceleration) == (ys[0], 0.0, 0.0)
    for y in ys[1:]:
        z = M @ z + K * y
        e = f.update(y)
        assert [e.angle, e.velocity, e.acceleration] == pytest.approx(list(z), rel=1e-12, abs=1e-12)


def test_tracking_filter_is_type_3():
    """A signal with constant second derivative is followed without lag once the poles decayed."""
    a, b, c = 0.1, 0.3, -0.7
    f = tracking()
    for k in range(400):
        t = k * T
        e = f.update(a + b * t + c * t * t)
    assert e.angle == pytest.approx(a + b * t + c * t * t, abs=1e-12)
    assert e.velocity == pytest.approx(b + 2 * c * t, abs=1e-9)
    assert e.acceleration == pytest.approx(2 * c, abs=1e-7)


def test_tracking_filter_lag_under_constant_jerk():
    """For a cubic the error settles at e = (I - M)^-1 (I - K H) w, where w = j (T^3/6, T^2/2, T) is
    what the constant-acceleration prediction misses per sample; as T -> 0 this is the continuous
    triple-pole observer's j/w^3, 3 j/w^2, 3 j/w (w = 2 pi f)."""
    j, f_hz = 2.0, 40.0
    M, K, F = error_matrix(T, f_hz)
    w = j * np.array([T ** 3 / 6, T ** 2 / 2, T])
    e_ss = np.linalg.solve(np.eye(3) - M, (np.eye(3) - np.outer(K, [1, 0, 0])) @ w)
    filt = tracking(f_hz)
    for k in range(600):
        t = k * T
        e = filt.update(j * t ** 3 / 6)
    err = np.array([e.angle - j * t ** 3 / 6, e.velocity - j * t ** 2 / 2, e.acceleration - j * t])
    assert err == pytest.approx(-e_ss, rel=1e-5)
    om = 2 * math.pi * f_hz
    assert -err == pytest.approx([j / om ** 3, 3 * j / om ** 2, 3 * j / om], rel=0.4)


def lag_bounds(bandwidth_hz, jerk):
    om = 2 * math.pi * bandwidth_hz
    return np.array([jerk / om ** 3, 3 * jerk / om ** 2, 3 * jerk / om])


def discrete_lag_per_jerk(bandwidth_hz):
    """Steady error for unit constant jerk: e = (I - M)^-1 (I - K H) (T^3/6, T^2/2, T)."""
    M, K, _ = error_matrix(T, bandwidth_hz)
    w = np.array([T ** 3 / 6, T ** 2 / 2, T])
    return np.abs(np.linalg.solve(np.eye(3) - M, (np.eye(3) - np.outer(K, [1, 0, 0])) @ w))


def test_tracking_filter_on_the_papers_sine_noiseless():
    """Noiseless: the errors of x1, x2, x3 are the quasi-static constant-jerk lag.

    The sine's jerk A w_r^3 changes slowly against the filter (w_r / 2 pi f < 1 %), so the peak
    errors equal the constant-jerk lag at the peak jerk; that lag is below the continuous
    triple-pole observer's jerk / w^3, 3 jerk / w^2, 3 jerk / w and tends to it as f T -> 0.
    """
    jerk = A_PAPER * W_PAPER ** 3
    for f_hz in (10.0, 20.0, 40.0):
        e = run(tracking(f_hz), PAPER, 6000)[1000:]
        peak = np.max(np.abs(e), axis=0)
        assert peak == pytest.approx(jerk * discrete_lag_per_jerk(f_hz), rel=0.03)
        assert np.all(peak <= 1.25 * lag_bounds(f_hz, jerk))
        assert np.all(peak >= 0.5 * lag_bounds(f_hz, jerk))
    assert discrete_lag_per_jerk(10.0) / lag_bounds(10.0, 1.0) == pytest.approx([1, 1, 1], rel=0.1)


def test_tracking_filter_on_the_papers_sine_with_the_ad_converter():
    """16 bit over 2 pi and 5e-5 rad noise: the errors are the lag plus filtered measurement noise.

    Measurement noise of variance s^2 = noise^2 + q^2/12 (the quantum q dithered by the noise)
    passes through n_k = M n_(k-1) + K v_k: its steady covariance is P = M P M' + K K' s^2.
    Bound: |error| <= lag + 5 sqrt(P_ii); the spread matches sqrt(P_ii) within 15 %.
    """
    sp = SensorParameters(adc_bits=16, range_min=-math.pi, range_max=math.pi, noise_std=5.0e-5, seed=3)
    sensor = AngleSensor(sp)
    M, K, _ = error_matrix(T, 40.0)
    s2 = sp.noise_std ** 2 + sensor.resolution ** 2 / 12
    P = np.zeros((3, 3))
    for _ in range(3000):
        P = M @ P @ M.T + np.outer(K, K) * s2
    sigma = np.sqrt(np.diag(P))
    e = run(tracking(40.0), PAPER, 8000, measure=sensor.read)[1000:]
    lag = lag_bounds(40.0, A_PAPER * W_PAPER ** 3)
    assert np.all(np.max(np.abs(e), axis=0) <= lag + 5 * sigma)
    assert np.std(e, axis=0) == pytest.approx(sigma, rel=0.15)
    assert np.all(np.isfinite(e))


def test_tracking_filter_set_params_keeps_the_state():
    f = tracking(40.0)
    for k in range(500):
        e = f.update(0.2 * k * T)                 # a ramp, tracked exactly
    f.set_params(FilterParameters(method="tracking", bandwidth_hz=10.0))
    e = f.update(0.2 * 500 * T)
    assert e.velocity == pytest.approx(0.2, rel=1e-9)  # no restart from zero rates
    f.reset()
    e = f.update(1.0)
    assert (e.angle, e.velocity, e.acceleration) == (1.0, 0.0, 0.0)


# --- Levant differentiator -----------------------------------------------------------------
def test_levant_converges_on_the_papers_sine():
    """|f'''| = A w^3 = 1.35 rad/s^3 <= L = 30: exact in continuous time after a finite transient.

    Sampled at T with the measurement held for the sample, the estimate leads or lags f by up to
    one sample (error up to T |f^(i+1)|) on top of Levant's sampling accuracy mu_i L T^(3-i);
    the bounds below use mu = (10, 100, 10), generous constants on the theory's scales.
    """
    L = 30.0
    e = run(levant(L), PAPER, 6000)
    assert np.max(np.abs(e[:50, 1])) > 0.3          # it starts with zero velocity estimate
    steady = np.max(np.abs(e[1000:]), axis=0)
    d = [A_PAPER * W_PAPER ** n for n in (1, 2, 3)]  # peaks of f', f'', f'''
    assert steady[0] <= T * d[0] + 10 * L * T ** 3
    assert steady[1] <= T * d[1] + 100 * L * T ** 2
    assert steady[2] <= T * d[2] + 10 * L * T
    assert steady[1] < 0.02 * d[0] and steady[2] < 0.2 * d[1]


def test_levant_with_noise_has_the_theorys_error_scales():
    """With measurement noise eps the errors scale as eps, eps^(2/3) L^(1/3), eps^(1/3) L^(2/3)."""
    L = 30.0
    sp = SensorParameters(adc_bits=16, noise_std=5.0e-5, seed=8)
    sensor = AngleSensor(sp)
    eps = math.sqrt(sp.noise_std ** 2 + sensor.resolution ** 2 / 12)
    e = run(levant(L), PAPER, 6000, measure=sensor.read)
    steady = np.max(np.abs(e[1000:]), axis=0)
    d = [A_PAPER * W_PAPER ** n for n in (1, 2, 3)]
    assert steady[0] <= T * d[0] + 10 * eps
    assert steady[1] <= T * d[1] + 3 * eps ** (2 / 3) * L ** (1 / 3)
    assert steady[2] <= T * d[2] + 3 * eps ** (1 / 3) * L ** (2 / 3)


@settings(max_examples=25, deadline=None, derandomize=True)
@given(st.lists(st.floats(-10.0, 10.0), min_size=1, max_size=60), st.sampled_from(["tracking", "levant"]))
def test_estimators_never_produce_nan(values, method):
    est = make_differentiator(T, FilterParameters(method=method))
    for v in values + [v + 1.0 for v in values]:   # including jumps
        e = est.update(v)
        assert isinstance(e, StateEstimate)
        assert all(math.isfinite(x) for x in (e.angle, e.velocity, e.acceleration))


def test_make_differentiator_by_name():
    assert isinstance(make_differentiator(T, FilterParameters(method="tracking")), TrackingFilter)
    assert isinstance(make_differentiator(T, FilterParameters(method="levant")), LevantDifferentiator)
    with pytest.raises(ValueError, match="unknown filter method 'kalman'"):
        make_differentiator(T, FilterParameters(method="kalman"))
