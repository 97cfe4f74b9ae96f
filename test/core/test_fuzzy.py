"""Fuzzy self-tuning of k_s: memberships of Fig. 3, Table 1, centre-average (22)."""
from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from circhyd_ros.core.fuzzy import INPUT_PEAKS, RULE_TABLE, memberships, normalized_gain

LABELS = ["NB", "NS", "ZO", "PS", "PB"]
# Table 1 of the paper, typed in again: rows s, columns ds/dt, both NB NS ZO PS PB.
TABLE_1 = [
    ["VB", "VB", "ZO", "VS", "VS"],
    ["VB", "MB", "ZO", "VS", "VS"],
    ["MB", "MS", "ZO", "MS", "MS"],
    ["MS", "MS", "MS", "MB", "VB"],
    ["VB", "VS", "VS", "MB", "VB"],
]
# Fig. 4: output singletons evenly spread over the normalized interval [0, 1].
SINGLETON = {"ZO": 0.0, "VS": 0.25, "MS": 0.5, "MB": 0.75, "VB": 1.0}


def fig3(x):
    """Fig. 3: triangles NS, ZO, PS of half-width 0.5 at -0.5, 0, 0.5; trapezoids NB, PB whose
    tops are flat from -1 (and beyond) and from 1 (and beyond)."""
    peaks = [-1.0, -0.5, 0.0, 0.5, 1.0]
    out = []
    for i, c in enumerate(peaks):
        if i == 0 and x <= c:
            out.append(1.0)
        elif i == 4 and x >= c:
            out.append(1.0)
        else:
            out.append(max(0.0, 1.0 - abs(x - c) / 0.5))
    return out


def brute_force(s, ds):
    """(22) over all 25 rules with product inference (inputs saturate at +-1 as in Fig. 3)."""
    ws, wd = fig3(max(-1.0, min(1.0, s))), fig3(max(-1.0, min(1.0, ds)))
    num = den = 0.0
    for i, j in itertools.product(range(5), range(5)):
        w = ws[i] * wd[j]
        num += SINGLETON[TABLE_1[i][j]] * w
        den += w
    return num / den


def test_rule_table_is_table_1():
    assert [list(row) for row in RULE_TABLE] == TABLE_1
    assert list(INPUT_PEAKS) == [-1.0, -0.5, 0.0, 0.5, 1.0]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.floats(-3.0, 3.0))
def test_memberships_follow_fig_3_and_partition_unity(x):
    mu = memberships(x)
    assert list(mu) == pytest.approx(fig3(max(-1.0, min(1.0, x))), abs=1e-12)
    assert all(0.0 <= m <= 1.0 for m in mu)
    assert sum(mu) == pytest.approx(1.0, abs=1e-12)
    assert sum(m > 0.0 for m in mu) <= 2


def test_membership_peaks_and_shoulders():
    for i, peak in enumerate(INPUT_PEAKS):
        mu = memberships(peak)
        assert mu[i] == 1.0 and sum(mu) == 1.0
    assert memberships(-1.0) == memberships(-7.0) == (1.0, 0.0, 0.0, 0.0, 0.0)
    assert memberships(1.0) == memberships(42.0) == (0.0, 0.0, 0.0, 0.0, 1.0)
    assert memberships(-0.75) == pytest.approx((0.5, 0.5, 0.0, 0.0, 0.0))
    assert memberships(0.25) == pytest.approx((0.0, 0.0, 0.5, 0.5, 0.0))


@settings(max_examples=500, deadline=None, derandomize=True)
@given(st.floats(-2.0, 2.0), st.floats(-2.0, 2.0))
def test_normalized_gain_is_the_centre_average_over_all_25_rules(s, ds):
    y = normalized_gain(s, ds)
    assert y == pytest.approx(brute_force(s, ds), abs=1e-12)
    assert 0.0 <= y <= 1.0


@pytest.mark.parametrize("i, j", list(itertools.product(range(5), range(5))))
def test_each_peak_combination_gives_its_table_1_singleton(i, j):
    assert normalized_gain(INPUT_PEAKS[i], INPUT_PEAKS[j]) == SINGLETON[TABLE_1[i][j]]


def test_gain_between_two_peaks_interpolates():
    # Halfway between s = ZO and s = PS at ds = ZO: rules ZO/ZO -> ZO and PS/ZO -> MS.
    assert normalized_gain(0.25, 0.0) == pytest.approx(0.5 * (0.0 + 0.5))
    # Beyond the range the inputs saturate.
    assert normalized_gain(5.0, -9.0) == normalized_gain(1.0, -1.0) == SINGLETON["VB"]
