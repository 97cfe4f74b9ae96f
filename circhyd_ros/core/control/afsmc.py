"""AFSMC (25): adaptive phi_hat (19)/(21) and the fuzzy proportional gain k_fs (22), Table 1."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..fuzzy import normalized_gain
from ..params import quantity, redefault
from .sliding_mode import AdaptiveParameters, SlidingModeController, SlidingModeParameters


@dataclass(frozen=True)
class AfsmcParameters(AdaptiveParameters):
    """AFSMC (25): adaptive law plus the fuzzy proportional gain k_fs of (22), Table 1.

    The defaults below and gain_min, gain_max are a tune study's best trial (docs/tuning.md,
    "The study that gave the defaults"), rounded to 3 digits; phi_2(0) is kept at 0.34."""

    c1: float = redefault(SlidingModeParameters, "c1", 2.39e4)
    c2: float = redefault(SlidingModeParameters, "c2", 86.7)
    boundary_layer: float = redefault(SlidingModeParameters, "boundary_layer", 10.9)
    integral_gain: float = redefault(AdaptiveParameters, "integral_gain", 2.8e4)
    gamma_1: float = redefault(AdaptiveParameters, "gamma_1", 2.14e-11)
    gamma_2: float = redefault(AdaptiveParameters, "gamma_2", 6.26e-4)
    gamma_3: float = redefault(AdaptiveParameters, "gamma_3", 2.98e-10)
    adaptation_dead_zone: float = redefault(AdaptiveParameters, "adaptation_dead_zone", 35.8)
    adaptation_filter_hz: float = redefault(AdaptiveParameters, "adaptation_filter_hz", 17.1)
    e_modification: float = redefault(AdaptiveParameters, "e_modification", 3.55e-4)
    sliding_surface_scale: float = quantity(
        150.0, "s that maps to 1 on the normalized fuzzy input axis (Fig. 3)", "rad/s^2", 1.0e-9, 1.0e9)
    sliding_rate_scale: float = quantity(
        3.0e4, "ds/dt that maps to 1 on the normalized fuzzy input axis (Fig. 3)", "rad/s^3", 1.0e-9, 1.0e12)
    gain_min: float = quantity(1.0e-3, "k_fs for the output singleton ZO (Fig. 4: normalized 0)",
                               "V*s^2/rad", 0.0, 1.0)
    gain_max: float = quantity(1.17e-3, "k_fs for the output singleton VB (Fig. 4: normalized 1)",
                               "V*s^2/rad", 0.0, 1.0)
    sliding_rate_time_constant: float = quantity(
        2.0e-3, "Low-pass time constant on the backward difference giving ds/dt", "s", 0.0, 1.0)

    def cross_field_problems(self) -> list[str]:
        out = super().cross_field_problems()
        if self.gain_min > self.gain_max:
            out.append(f"gain_min ({self.gain_min:g}) must not exceed gain_max ({self.gain_max:g})")
        return out


class Afsmc(SlidingModeController):
    """AFSMC (25): adaptive phi_hat (19)/(21), fuzzy k_fs (22), boundary layer (24)."""

    law = "afsmc"
    summary = "afsmc (25)"
    adaptive = True
    fuzzy = True
    parameter_class = AfsmcParameters

    def _proportional_gain(self, s: float, s_rate: float) -> float:
        p = self._params
        if not (math.isfinite(s) and math.isfinite(s_rate)):
            return math.nan          # (22) is undefined there; the caller sees a non-finite command
        y = normalized_gain(s / p.sliding_surface_scale, s_rate / p.sliding_rate_scale)
        return p.gain_min + (p.gain_max - p.gain_min) * y
