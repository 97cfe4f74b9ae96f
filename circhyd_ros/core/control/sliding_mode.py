"""What the sliding-mode laws share: surface (11), equivalent control (14), approaching term
(15)/(23) with the boundary layer (24), and the adaptive law (19) under the projection (21).

Where the paper writes the second derivative of theta_d in (14), (16), (19), (25), the third is
used: the regressor of phi_1 is c1 e2 + c2 e3 + d^3 theta_d / dt^3 (from (12)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..differentiators import StateEstimate
from ..params import ParameterGroup, quantity
from ..reference import ReferenceSample
from .base import ControlOutput, Controller, saturation


def proportional_gain_field(default: float) -> float:
    """The fixed k_s of (15), with a law's own default."""
    return quantity(default, "Proportional gain k_s of the approaching term (15)", "V*s^2/rad", 0.0, 1.0)


@dataclass(frozen=True)
class SlidingModeParameters(ParameterGroup):
    """Sliding surface (11), boundary layer (24) and the model parameters phi of (14)."""

    c1: float = quantity(37000.0, "Sliding surface (11) coefficient c_1", "1/s^2", 0.0, 1.0e7)
    c2: float = quantity(105.0, "Sliding surface (11) coefficient c_2", "1/s", 0.0, 1.0e5)
    switching_gain: float = quantity(2.5e-3, "Switching gain eta_s of (15); must exceed the bound D of d_t",
                                     "V", 0.0, 10.0)
    boundary_layer: float = quantity(34.0, "Boundary layer thickness sigma of (24); 0 gives sgn(s) of (15)",
                                     "rad/s^2", 0.0, 1.0e6)
    phi_1_initial: float = quantity(1.1e-6, "phi_1 of (9) used by (14) (the estimate at start when "
                                    "adaptive; Table 3: 1.1e-6)", "V*s^3/rad", 0.0, 1.0)
    phi_2_initial: float = quantity(0.30, "phi_2 of (9) used by (14) (the estimate at start when adaptive; "
                                    "Table 3: 0.37)", "V*s/rad", 0.0, 100.0)
    phi_3_initial: float = quantity(4.8e-4, "phi_3 of (9) used by (14) (the estimate at start when adaptive); "
                                    "Table 2 implies 4.8e-4, Table 3 prints 9.6e-3", "V*s^2/rad", 0.0, 10.0)


@dataclass(frozen=True)
class AdaptiveParameters(SlidingModeParameters):
    """Adaptation law (19) with projection (21) onto [phi_min, phi_max] (Assumption 2)."""

    gamma_1: float = quantity(1.0e-11, "Adaptation rate gamma_1 of (19)", "", 0.0, 1.0)
    gamma_2: float = quantity(3.0e-5, "Adaptation rate gamma_2 of (19)", "", 0.0, 1.0)
    gamma_3: float = quantity(2.3e-11, "Adaptation rate gamma_3 of (19)", "", 0.0, 1.0)
    phi_1_min: float = quantity(1.1e-7, "Projection (21) lower bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_1_max: float = quantity(1.1e-5, "Projection (21) upper bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_2_min: float = quantity(3.7e-2, "Projection (21) lower bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_2_max: float = quantity(3.7, "Projection (21) upper bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_3_min: float = quantity(4.8e-5, "Projection (21) lower bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    phi_3_max: float = quantity(9.6e-4, "Projection (21) upper bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    adaptation_dead_zone: float = quantity(
        100.0, "Adapt on s_delta = s - delta sat(s/delta) instead of s (Slotine's boundary-layer dead zone): "
        "sensor noise in e3 enters both s and the phi_1 regressor, so (19) on s alone drifts phi_hat "
        "(bias ~ c2 <e3 noise^2>); 0 gives the paper's law exactly", "rad/s^2", 0.0, 1.0e6)

    def cross_field_problems(self) -> list[str]:
        out = []
        for i in (1, 2, 3):
            lo, x0, hi = (getattr(self, f"phi_{i}_{k}") for k in ("min", "initial", "max"))
            if not lo <= hi:
                out.append(f"phi_{i}_min ({lo:g}) must not exceed phi_{i}_max ({hi:g})")
            elif not lo <= x0 <= hi:
                out.append(f"phi_{i}_initial ({x0:g}) must lie in [phi_{i}_min, phi_{i}_max] = "
                           f"[{lo:g}, {hi:g}] (projection (21) needs it)")
        return out


class SlidingModeController(Controller):
    """Sliding surface (11), equivalent control (14), approaching term (15)/(23).

    Subclasses choose whether phi_hat adapts (19)/(21) and whether k_s is fuzzy (22).
    """

    adaptive: ClassVar[bool] = False
    fuzzy: ClassVar[bool] = False

    def reset(self) -> None:
        p = self._params
        self.phi_hat = [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
        self._s_prev: float | None = None
        self._s_rate = 0.0

    def reset_memory(self) -> None:
        """Clear the ds/dt backward difference and its low-pass; keep phi_hat (bounded by (21))."""
        self._s_prev = None
        self._s_rate = 0.0

    def set_params(self, params: SlidingModeParameters) -> None:
        super().set_params(params)
        if not self.adaptive:
            self.phi_hat = [params.phi_1_initial, params.phi_2_initial, params.phi_3_initial]
        else:  # keep the estimates, inside the (possibly new) projection bounds
            self.phi_hat = [min(max(v, getattr(params, f"phi_{i}_min")), getattr(params, f"phi_{i}_max"))
                            for i, v in enumerate(self.phi_hat, start=1)]

    def _proportional_gain(self, s: float, s_rate: float) -> float:
        return self._params.proportional_gain

    def update(self, estimate: StateEstimate, reference: ReferenceSample) -> ControlOutput:
        p = self._params
        x1, x2, x3 = estimate.angle, estimate.velocity, estimate.acceleration
        e1 = reference.angle - x1                                   # (10)
        e2 = reference.velocity - x2
        e3 = reference.acceleration - x3
        s = p.c1 * e1 + p.c2 * e2 + e3                              # (11)
        s_rate = self._sliding_rate(s)
        regressor_1 = p.c1 * e2 + p.c2 * e3 + reference.jerk        # third derivative, see module doc
        ph1, ph2, ph3 = self.phi_hat
        u_eq = ph1 * regressor_1 + ph2 * x2 + ph3 * x3              # (14)
        k = self._proportional_gain(s, s_rate)
        sigma = p.boundary_layer
        switching = saturation(s / sigma) if sigma > 0.0 else (math.copysign(1.0, s) if s else 0.0)
        u_ap = k * s + p.switching_gain * switching                 # (15), (23)-(24)
        u = u_eq + u_ap                                             # (16), (25)
        if self.adaptive:
            delta = p.adaptation_dead_zone
            s_delta = s - delta * saturation(s / delta) if delta > 0.0 else s
            self._adapt(s_delta * regressor_1, s_delta * x2, s_delta * x3)
        return ControlOutput(self._clamp(u), u, e1, s, s_rate, (ph1, ph2, ph3), k, u_eq, u_ap)

    def _sliding_rate(self, s: float) -> float:
        """ds/dt from a backward difference through a first-order low-pass."""
        if self._s_prev is not None:
            T = self.sample_period
            tau = getattr(self._params, "sliding_rate_time_constant", 0.0)
            raw = (s - self._s_prev) / T
            self._s_rate += T / (tau + T) * (raw - self._s_rate)
        self._s_prev = s
        return self._s_rate

    def _adapt(self, psi_1: float, psi_2: float, psi_3: float) -> None:
        """Adaptive law (19) under the projection (21), integrated over one sample (Euler)."""
        p = self._params
        T = self.sample_period
        bounds = ((p.phi_1_min, p.phi_1_max), (p.phi_2_min, p.phi_2_max), (p.phi_3_min, p.phi_3_max))
        rates = (p.gamma_1 * psi_1, p.gamma_2 * psi_2, p.gamma_3 * psi_3)
        for i, ((lo, hi), rate) in enumerate(zip(bounds, rates)):
            value = self.phi_hat[i]
            if not math.isfinite(rate):
                continue                                            # never let a NaN/inf into phi_hat
            if (value >= hi and rate > 0.0) or (value <= lo and rate < 0.0):
                continue                                            # (21): stop at the bound
            self.phi_hat[i] = min(max(value + T * rate, lo), hi)
