"""PID, the baseline of Sec. IV: on e = theta_d - x1, output clamp, conditional-integration
anti-windup and a filtered derivative."""
from __future__ import annotations

from dataclasses import dataclass

from ..differentiators import StateEstimate
from ..params import ParameterGroup, quantity
from ..reference import ReferenceSample
from .base import ControlOutput, Controller, clamp


@dataclass(frozen=True)
class PidParameters(ParameterGroup):
    """PID baseline of Sec. IV on e = theta_d - x1.

    Tuned default: the plant is close to an integrator (velocity ~ u / phi_2), so PI already makes
    the loop type 2; derivative action only amplified sensor noise.  k_p = 4, k_i = 500 hold the
    whole robustness matrix (docs/robustness.md): k_p = 6, k_i = 1000 tracked the paper's sine
    to 0.03 deg but drove the joint to the end stops with 10 kg on a gait and 20 kg on the sine
    (the payload lowers the lightly damped hydraulic resonance).  The paper's gains are in
    config/paper_gains.yaml.
    """

    kp: float = quantity(4.0, "Proportional gain", "V/rad", 0.0, 1.0e5)
    ki: float = quantity(500.0, "Integral gain", "V/(rad*s)", 0.0, 1.0e6)
    kd: float = quantity(0.0, "Derivative gain", "V*s/rad", 0.0, 1.0e3)
    derivative_time_constant: float = quantity(2.0e-3, "First-order filter on the derivative term", "s",
                                               0.0, 1.0)
    output_limit: float = quantity(10.0, "Output clamp; the integrator stops while clamped (anti-windup)",
                                   "V", 0.0, 100.0)


class Pid(Controller):
    """PID on e = theta_d - x1 with output clamp, anti-windup and a filtered derivative."""

    law = "pid"
    summary = "pid"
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
        return ControlOutput(clamp(u, limit), u, e, 0.0, 0.0, (0.0, 0.0, 0.0), p.kp, 0.0, 0.0)
