"""Fuzzy self-tuning of the proportional gain, Sec. III-B: Table 1 and eq. (22).

Inputs s and ds/dt are scaled to [-1, 1] (values beyond saturate) and each is described by five
memberships (Fig. 3): NB and PB trapezoidal shoulders, NS, ZO, PS triangles, peaks at
-1, -0.5, 0, 0.5, 1.  The output singletons (Fig. 4) ZO, VS, MS, MB, VB sit at 0, 0.25, 0.5,
0.75, 1.  Singleton fuzzification, product inference and centre-average defuzzification (22)
give the normalized gain; the controller maps it onto [gain_min, gain_max].
"""
from __future__ import annotations

INPUT_LABELS = ("NB", "NS", "ZO", "PS", "PB")
INPUT_PEAKS = (-1.0, -0.5, 0.0, 0.5, 1.0)
OUTPUT_SINGLETONS = {"ZO": 0.0, "VS": 0.25, "MS": 0.5, "MB": 0.75, "VB": 1.0}

# Table 1: rows are s, columns are ds/dt, both in the order NB NS ZO PS PB.
RULE_TABLE = (
    ("VB", "VB", "ZO", "VS", "VS"),
    ("VB", "MB", "ZO", "VS", "VS"),
    ("MB", "MS", "ZO", "MS", "MS"),
    ("MS", "MS", "MS", "MB", "VB"),
    ("VB", "VS", "VS", "MB", "VB"),
)
#: Table 1 as output singleton values: RULE_VALUES[i][j] for the labels of s (row i) and ds/dt (column j).
RULE_VALUES = tuple(tuple(OUTPUT_SINGLETONS[label] for label in row) for row in RULE_TABLE)


def memberships(x: float) -> tuple[float, float, float, float, float]:
    """Degrees of NB, NS, ZO, PS, PB (Fig. 3) for a normalized input ``x``."""
    x = min(max(x, -1.0), 1.0)
    out = []
    for i, peak in enumerate(INPUT_PEAKS):
        if (i == 0 and x <= peak) or (i == 4 and x >= peak):
            out.append(1.0)  # shoulder
        else:
            out.append(max(0.0, 1.0 - abs(x - peak) / 0.5))
    return tuple(out)  # type: ignore[return-value]


def _active(x: float) -> tuple[int, float, float]:
    """Index i of the left active membership and degrees of labels i and i + 1."""
    x = min(max(x, -1.0), 1.0)
    i = min(int((x + 1.0) * 2.0), 3)
    # Clipped: where (x + 1) * 2 rounds up to the next cell, x lies a rounding error left of
    # its peak and the unclipped weight would be a tiny negative number.
    w_right = min(max((x - INPUT_PEAKS[i]) * 2.0, 0.0), 1.0)
    return i, 1.0 - w_right, w_right


def normalized_gain(s_normalized: float, s_rate_normalized: float) -> float:
    """Centre-average defuzzification (22) over the rules of Table 1, product inference.

    Only the (at most) four rules with non-zero firing strength are evaluated; the result
    equals the sum over all 25 rules since the memberships of Fig. 3 vanish elsewhere.
    """
    i, a0, a1 = _active(s_normalized)
    j, b0, b1 = _active(s_rate_normalized)
    r0, r1 = RULE_VALUES[i], RULE_VALUES[i + 1]
    num = a0 * (b0 * r0[j] + b1 * r0[j + 1]) + a1 * (b0 * r1[j] + b1 * r1[j + 1])
    den = (a0 + a1) * (b0 + b1)
    return num / den
