"""ASMC (16): the sliding-mode law with adaptive phi_hat (19)/(21) and a fixed k_s."""
from __future__ import annotations

from dataclasses import dataclass

from .sliding_mode import AdaptiveParameters, SlidingModeController, proportional_gain_field


@dataclass(frozen=True)
class AsmcParameters(AdaptiveParameters):
    """ASMC (16): adaptive law (19)/(21), fixed k_s, sat(s/sigma) of (24)."""

    proportional_gain: float = proportional_gain_field(6.0e-4)


class Asmc(SlidingModeController):
    """ASMC (16): adaptive phi_hat (19)/(21), fixed k_s, boundary layer (24)."""

    law = "asmc"
    summary = "asmc (16)"
    adaptive = True
    parameter_class = AsmcParameters
