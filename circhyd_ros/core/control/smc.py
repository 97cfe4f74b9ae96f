"""SMC, the paper's baseline of Sec. IV: exponential reaching (15)-(16) with fixed phi and k_s."""
from __future__ import annotations

from dataclasses import dataclass

from ..params import redefault
from .sliding_mode import SlidingModeController, SlidingModeParameters, proportional_gain_field


@dataclass(frozen=True)
class SmcParameters(SlidingModeParameters):
    """Exponential-reaching SMC baseline of Sec. IV: (16) with fixed phi and fixed k_s.

    Tuned on its own: with AFSMC's c1, c2 and a fixed k_s it reaches 1.7 deg with 10 kg, its
    fixed phi_1 being then 8 times too small.
    """

    c1: float = redefault(SlidingModeParameters, "c1", 2.0e4)
    c2: float = redefault(SlidingModeParameters, "c2", 150.0)
    proportional_gain: float = proportional_gain_field(1.0e-3)


class Smc(SlidingModeController):
    """Exponential-reaching SMC of Sec. IV: fixed phi, fixed k_s (the paper's baseline)."""

    law = "smc"
    summary = "smc (exponential reaching)"
    parameter_class = SmcParameters
