"""Angle sensor and A/D converter: quantization, clipping, seeded noise."""
from __future__ import annotations

import math
import random
import statistics

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from circhyd_ros.core.params import SensorParameters
from circhyd_ros.core.sensor import AngleSensor


def sensor(**kw):
    values = {"adc_bits": 12, "range_min": -math.pi, "range_max": math.pi, "noise_std": 0.0, "seed": 7}
    values.update(kw)
    return AngleSensor(SensorParameters(**values))


def grid_index(s, y):
    return (y - s.params.range_min) / s.resolution - 0.5


@pytest.mark.parametrize("bits, lo, hi", [(12, -math.pi, math.pi), (16, -1.0, 2.0), (4, -0.5, 0.5), (24, -6.0, 0.0)])
def test_quantization_step_is_range_over_2_to_the_bits(bits, lo, hi):
    s = sensor(adc_bits=bits, range_min=lo, range_max=hi)
    assert s.resolution == pytest.approx((hi - lo) / 2 ** bits, rel=1e-15)


@settings(max_examples=200, deadline=None, derandomize=True)
@given(angle=st.floats(-10.0, 10.0), bits=st.integers(4, 20))
def test_readings_are_cell_centres_on_the_grid_and_clipped(angle, bits):
    s = sensor(adc_bits=bits)
    y = s.read(angle)
    k = grid_index(s, y)
    assert abs(k - round(k)) < 1e-6
    assert 0 <= round(k) <= 2 ** bits - 1
    lo, hi = s.params.range_min, s.params.range_max
    if lo <= angle < hi:
        assert abs(y - angle) <= 0.5 * s.resolution * (1 + 1e-9)
        # the centre of the cell that contains the angle
        assert lo + round(k) * s.resolution <= angle + 1e-12
        assert angle < lo + (round(k) + 1) * s.resolution + 1e-12
    elif angle >= hi:
        assert y == pytest.approx(hi - 0.5 * s.resolution)
    else:
        assert y == pytest.approx(lo + 0.5 * s.resolution)


def test_noisy_readings_stay_on_the_grid():
    s = sensor(noise_std=1e-3)
    for x in [0.1 * i for i in range(-30, 31)]:
        k = grid_index(s, s.read(x))
        assert abs(k - round(k)) < 1e-6


def test_same_seed_same_sequence_and_reset_restarts_it():
    a, b = sensor(noise_std=1e-3, seed=11), sensor(noise_std=1e-3, seed=11)
    xs = [math.sin(0.01 * k) for k in range(300)]
    ya, yb = [a.read(x) for x in xs], [b.read(x) for x in xs]
    assert ya == yb
    c = sensor(noise_std=1e-3, seed=12)
    assert [c.read(x) for x in xs] != ya
    a.reset()
    assert [a.read(x) for x in xs] == ya


def test_set_params_reseeds_only_for_a_new_seed():
    xs = [0.0] * 50
    a, ref = sensor(noise_std=1e-3, seed=3), sensor(noise_std=1e-3, seed=3)
    first = [a.read(x) for x in xs]
    assert first == [ref.read(x) for x in xs]
    a.set_params(SensorParameters(adc_bits=12, noise_std=1e-3, seed=3))     # same seed: continues
    assert [a.read(x) for x in xs] == [ref.read(x) for x in xs]
    a.set_params(SensorParameters(adc_bits=12, noise_std=1e-3, seed=4))     # new seed: restarts
    fresh = sensor(noise_std=1e-3, seed=4)
    assert [a.read(x) for x in xs] == [fresh.read(x) for x in xs]


def test_noise_standard_deviation():
    """With the quantum far below sigma, the readings' spread is sqrt(sigma^2 + q^2/12).

    n = 20000 samples: the sample standard deviation has relative standard error 1/sqrt(2n) = 0.5 %.
    """
    sigma = 1.0e-3
    s = sensor(adc_bits=24, noise_std=sigma, seed=5)
    errors = [s.read(0.2) - 0.2 for _ in range(20000)]
    expected = math.sqrt(sigma ** 2 + s.resolution ** 2 / 12)
    assert statistics.pstdev(errors) == pytest.approx(expected, rel=0.03)
    assert abs(statistics.fmean(errors)) < 4 * sigma / math.sqrt(len(errors)) + s.resolution


def test_noise_free_reading_is_deterministic_quantization():
    s = sensor(adc_bits=8, range_min=-1.0, range_max=1.0)
    q = 2.0 / 256
    rng = random.Random(0)
    for _ in range(500):
        x = rng.uniform(-1.0, 1.0)
        assert s.read(x) == pytest.approx(-1.0 + (math.floor((x + 1.0) / q) + 0.5) * q, abs=1e-12)
