"""The control laws of Sec. III and the baselines of Sec. IV, behind one interface.

``update(estimate, reference)`` takes x1, x2, x3 (:class:`StateEstimate`) and theta_d with three
derivatives (:class:`ReferenceSample`) once per sample and returns a :class:`ControlOutput`.

* :class:`Afsmc`: eq. (25): equivalent control (14) with adaptive law (19), projection (21),
  fuzzy proportional gain (22) and boundary layer (24).
* :class:`Asmc`: eq. (16) with sat(s/sigma) and a fixed k_s, adaptive.
* :class:`Smc`: exponential reaching (15)-(16) with fixed phi, fixed k_s.
* :class:`Pid`: PID on e = theta_d - x1, output clamp, conditional-integration anti-windup,
  filtered derivative.

Where the paper writes the second derivative of theta_d in (14), (16), (19), (25), the third is
used: the regressor of phi_1 is c1 e2 + c2 e3 + d^3 theta_d / dt^3 (from (12)).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from .differentiators import StateEstimate
from .fuzzy import normalized_gain
from .params import (AfsmcParameters, AsmcParameters, ParameterGroup, PidParameters,
                     SlidingModeParameters, SmcParameters)
from .reference import ReferenceSample


@dataclass(frozen=True)
class ControlOutput:
    """One control step: the valve command and what produced it."""

    command: float                 # u sent to the valve, within the limits (V)
    unsaturated: float             # u before the output clamp (V)
    error: float                   # e1 = theta_d - x1 (rad)
    sliding_surface: float         # s of (11)
    sliding_surface_rate: float    # ds/dt estimate (fuzzy input)
    phi_hat: tuple[float, float, float]
    proportional_gain: float       # k_fs of (22) (or the fixed k_s)
    equivalent: float              # u_eq of (14)
    approaching: float             # u_ap of (15)/(23)


def saturation(x: float) -> float:
    """sat of (24) for an already scaled argument s / sigma."""
    return x if -1.0 <= x <= 1.0 else math.copysign(1.0, x)


class Controller(ABC):
    """Common interface; subclasses name their law and parameter class."""

    law: ClassVar[str]
    parameter_class: ClassVar[type[ParameterGroup]]

    def __init__(self, params: ParameterGroup | None = None, sample_period: float = 1.0e-3,
                 valve_limit: float = 10.0):
        if not sample_period > 0.0:
            raise ValueError(f"sample_period must be positive (got {sample_period!r})")
        if not valve_limit > 0.0:
            raise ValueError(f"valve_limit must be positive (got {valve_limit!r})")
        self.sample_period = float(sample_period)
        self.valve_limit = float(valve_limit)
        self._params = (params or self.parameter_class()).validated()
        self.reset()

    @property
    def params(self):
        return self._params

    def set_params(self, params: ParameterGroup) -> None:
        """New gains from the next step on; the adaptive and integral state carries over."""
        if not isinstance(params, self.parameter_class):
            raise TypeError(f"{self.law} takes {self.parameter_class.__name__}, not {type(params).__name__}")
        self._params = params.validated()

    @abstractmethod
    def reset(self) -> None:
        """Back to the initial state: estimates phi_hat(0), integrators and filters cleared."""

    def reset_memory(self) -> None:
        """Forget what was built from past samples and would be stale after a gap in the input.

        The ROS controller calls it when estimates resume after its watchdog tripped, or after a
        gap of more missed samples than it bridges.  Laws without a narrower rule reset fully.
        """
        self.reset()

    @abstractmethod
    def update(self, estimate: StateEstimate, reference: ReferenceSample) -> ControlOutput:
        """One control step."""

    def _clamp(self, u: float) -> float:
        lim = self.valve_limit
        return min(max(u, -lim), lim)


class SlidingModeController(Controller):
    """Sliding surface (11), equivalent control (14), approaching term (15)/(23).

    Subclasses choose whether phi_hat adapts (19)/(21) and whether k_s is fuzzy (22).
    """

    adaptive: ClassVar[bool] = False
    fuzzy: ClassVar[bool] = False
    parameter_class = SmcParameters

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


class Smc(SlidingModeController):
    """Exponential-reaching SMC of Sec. IV: fixed phi, fixed k_s (the paper's baseline)."""

    law = "smc"
    parameter_class = SmcParameters


class Asmc(SlidingModeController):
    """ASMC (16): adaptive phi_hat (19)/(21), fixed k_s, boundary layer (24)."""

    law = "asmc"
    adaptive = True
    parameter_class = AsmcParameters


class Afsmc(SlidingModeController):
    """AFSMC (25): adaptive phi_hat (19)/(21), fuzzy k_fs (22), boundary layer (24)."""

    law = "afsmc"
    adaptive = True
    fuzzy = True
    parameter_class = AfsmcParameters

    def _proportional_gain(self, s: float, s_rate: float) -> float:
        p = self._params
        if not (math.isfinite(s) and math.isfinite(s_rate)):
            return math.nan          # (22) is undefined there; the caller sees a non-finite command
        y = normalized_gain(s / p.sliding_surface_scale, s_rate / p.sliding_rate_scale)
        return p.gain_min + (p.gain_max - p.gain_min) * y


class Pid(Controller):
    """PID on e = theta_d - x1 with output clamp, anti-windup and a filtered derivative."""

    law = "pid"
    parameter_class = PidParameters

    def reset(self) -> None:
        self._integral = 0.0
        self._derivative = 0.0
        self._e_prev: float | None = None

    def update(self, estimate: StateEstimate, reference: ReferenceSample) -> ControlOutput:
        p = self._params
        T = self.sample_period
        e = reference.angle - estimate.angle
        if self._e_prev is not None:
            tau = p.derivative_time_constant
            self._derivative = (tau * self._derivative + p.kd * (e - self._e_prev)) / (tau + T)
        self._e_prev = e
        limit = min(p.output_limit, self.valve_limit)
        u_pd = p.kp * e + self._derivative
        candidate = self._integral + p.ki * e * T
        u_try = u_pd + candidate
        # Conditional integration: integrate unless that drives the output further into the clamp.
        if -limit <= u_try <= limit or (u_try > limit and e < 0.0) or (u_try < -limit and e > 0.0):
            self._integral = candidate
        u = u_pd + self._integral
        out = min(max(u, -limit), limit)
        return ControlOutput(out, u, e, 0.0, 0.0, (0.0, 0.0, 0.0), p.kp, 0.0, 0.0)


CONTROLLERS: dict[str, type[Controller]] = {c.law: c for c in (Afsmc, Asmc, Smc, Pid)}


def make_controller(law: str, params: ParameterGroup | None = None, sample_period: float = 1.0e-3,
                    valve_limit: float = 10.0) -> Controller:
    """A controller by law name (afsmc, asmc, smc, pid)."""
    try:
        cls = CONTROLLERS[law]
    except KeyError:
        raise ValueError(f"unknown controller law {law!r}; choose one of {', '.join(CONTROLLERS)}") from None
    return cls(params, sample_period, valve_limit)
