"""What the sliding-mode laws share: surface (11), equivalent control (14), approaching term
(15)/(23) with the boundary layer (24), and the adaptive law (19) under the projection (21),
optionally with a composite (prediction-error) term that lets phi_hat identify (9)
(docs/robustness.md, "Identification: composite adaptation").

Where the paper writes the second derivative of theta_d in (14), (16), (19), (25), the third is
used: the regressor of phi_1 is c1 e2 + c2 e3 + d^3 theta_d / dt^3 (from (12)).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

from ..differentiators import StateEstimate
from ..params import ParameterGroup, quantity, redefault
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
    integral_gain: float = quantity(
        0.0, "c_0 of an integral term c_0 int(e_1) dt added to the sliding surface (11) (frozen while the "
        "valve is clamped); needs c_0 < c_1 c_2 (Hurwitz). 0 gives (11) as printed", "1/s^3", 0.0, 1.0e8)
    desired_compensation: bool = quantity(
        False, "Desired compensation (Sadegh and Horowitz): phi_2, phi_3 of (14) multiply dtheta_d, d2theta_d "
        "instead of x2, x3, and the adaptation (19) uses the regressor (d3theta_d, dtheta_d, d2theta_d), free "
        "of the sensor noise x2, x3 carry. false gives (14), (19) as printed")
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

    def cross_field_problems(self) -> list[str]:
        if self.integral_gain >= self.c1 * self.c2:
            return [f"integral_gain ({self.integral_gain:g}) must be below c1 * c2 ({self.c1 * self.c2:g}): "
                    "s^3 + c2 s^2 + c1 s + c0 must be Hurwitz"]
        return []


@dataclass(frozen=True)
class AdaptiveParameters(SlidingModeParameters):
    """Adaptation law (19) with projection (21) onto [phi_min, phi_max] (Assumption 2)."""

    gamma_1: float = quantity(1.0e-11, "Adaptation rate gamma_1 of (19)", "", 0.0, 1.0)
    gamma_2: float = quantity(3.0e-5, "Adaptation rate gamma_2 of (19)", "", 0.0, 1.0)
    gamma_3: float = quantity(2.3e-11, "Adaptation rate gamma_3 of (19)", "", 0.0, 1.0)
    # Projection (21): phi of (9) over beta_e, P_s, J_l, B_t and leakage each +-30 % and a payload of
    # 0-20 kg (plant.generalized_parameter_ranges), rounded outwards.
    phi_1_min: float = quantity(5.3e-7, "Projection (21) lower bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_1_max: float = quantity(2.9e-5, "Projection (21) upper bound of phi_1", "V*s^3/rad", 0.0, 1.0)
    phi_2_min: float = quantity(0.32, "Projection (21) lower bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_2_max: float = quantity(0.46, "Projection (21) upper bound of phi_2", "V*s/rad", 0.0, 100.0)
    phi_3_min: float = quantity(2.9e-4, "Projection (21) lower bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    phi_3_max: float = quantity(7.8e-3, "Projection (21) upper bound of phi_3", "V*s^2/rad", 0.0, 10.0)
    phi_2_initial: float = redefault(SlidingModeParameters, "phi_2_initial", 0.34)
    adaptation_dead_zone: float = quantity(
        100.0, "Adapt on s_delta = s - delta sat(s/delta) instead of s (Slotine's boundary-layer dead zone): "
        "sensor noise in e3 enters both s and the phi_1 regressor, so (19) on s alone drifts phi_hat "
        "(bias ~ c2 <e3 noise^2>); 0 gives the paper's law exactly", "rad/s^2", 0.0, 1.0e6)
    adaptation_filter_hz: float = quantity(
        50.0, "Cut-off of one first-order low-pass applied alike to s and the regressors of (19) before their "
        "product, so that the sensor noise both carry (through e3) does not bias phi_hat; 0 = (19) as printed",
        "Hz", 0.0, 1.0e3)
    sigma_modification: float = quantity(
        0.0, "sigma-modification (Ioannou): leakage -sigma (phi_hat - phi(0)) added to (19), bounding phi_hat "
        "without persistent excitation; 0 gives (19) as printed", "1/s", 0.0, 1.0e3)
    e_modification: float = quantity(
        1.0e-3, "e-modification (Narendra): leakage -nu |s| (phi_hat - phi(0)) added to (19), vanishing with s; "
        "0 gives (19) as printed", "s/rad", 0.0, 1.0e3)
    composite_gain: float = quantity(
        0.0, "kappa of composite adaptation (Slotine and Li): the prediction error of (9) on signals filtered alike "
        "(prediction_filter_hz) enters (19) as -gamma_i kappa (R phi_hat - Q)_i (instantaneously w_i eps / m), so "
        "that phi_hat identifies the plant on an exciting trajectory; 0 gives (19) as printed", "rad/(s^2*V)",
        0.0, 1.0e12)
    prediction_normalization: float = quantity(
        1.0e-6, "nu of the normalisation 1 + nu |W_f|^2 of the composite term (W_f: filtered d3theta, "
        "dtheta, d2theta of (9))", "s^6/rad^2", 0.0, 1.0e6)
    prediction_filter_hz: float = quantity(
        10.0, "Cut-off of the fourth-order low-pass H applied alike to u and x1 for the composite term (its "
        "regressors are p^3 H x1, p H x1, p^2 H x1)", "Hz", 0.1, 1.0e3)
    prediction_memory: float = quantity(
        2.0, "Time constant of the means R of w w^T / m and Q of w u_f / m in the composite term (Kreisselmeier's "
        "integral cost: the estimate follows the whole recent excitation, not the instant's); 0 gives the "
        "instantaneous kappa w eps / m", "s", 0.0, 1.0e4)
    prediction_disturbance_gain: float = quantity(
        0.0, "Adaptation rate gamma_d of d_hat_0 + d_hat_1 sin(x1), the estimate of d_t of (9) (constant load, "
        "payload gravity of (7)) inside the composite term's prediction error (not used in (14)); 0 leaves d_t "
        "out of the prediction", "V*s/rad", 0.0, 1.0)

    def cross_field_problems(self) -> list[str]:
        out = super().cross_field_problems()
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
    LONG_TERM_STATE = ("phi_hat", "_error_integral", "disturbance_hat")

    def reset(self) -> None:
        p = self._params
        self.phi_hat = [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
        self._s_prev: float | None = None
        self._s_rate = 0.0
        self._error_integral = 0.0
        self._adaptation_inputs: list[float] | None = None   # low-passed s, psi_1..3 of (19)
        self._prediction_inputs: list[float] | None = None   # the low-pass stages of x1, u, sin(x1)
        self.disturbance_hat = [0.0, 0.0]                    # d_hat_0, d_hat_1 of the composite term
        self._prediction_memory: list[float] = []            # R, Q of the composite term
        self._command_prev = 0.0                             # the clamped u of the previous sample

    def reset_memory(self) -> None:
        """Clear the ds/dt backward difference and the low-passes (the composite term's means too);
        keep phi_hat (bounded by (21)), d_hat and the integral of e1."""
        self._s_prev = None
        self._s_rate = 0.0
        self._adaptation_inputs = None
        self._prediction_inputs = None
        self._prediction_memory = []

    def set_params(self, params: SlidingModeParameters) -> None:
        old = self._params
        super().set_params(params)
        if getattr(old, "prediction_filter_hz", None) != getattr(params, "prediction_filter_hz", None) or \
                (getattr(old, "composite_gain", 0.0) > 0.0) != (getattr(params, "composite_gain", 0.0) > 0.0):
            self._prediction_inputs = None      # the prediction's filters and means restart (d_hat kept)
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
        c0 = p.integral_gain
        s = c0 * self._error_integral + p.c1 * e1 + p.c2 * e2 + e3  # (11), plus c0 int(e1) if c0 > 0
        s_rate = self._sliding_rate(s)
        regressor_1 = c0 * e1 + p.c1 * e2 + p.c2 * e3 + reference.jerk  # third derivative, see module doc
        ph1, ph2, ph3 = self.phi_hat
        if p.desired_compensation:   # Sadegh-Horowitz: the regressor on theta_d, free of the noise in x2, x3
            psi = (reference.jerk, reference.velocity, reference.acceleration)
            u_eq = ph1 * regressor_1 + ph2 * psi[1] + ph3 * psi[2]
        else:
            psi = (regressor_1, x2, x3)
            u_eq = ph1 * regressor_1 + ph2 * x2 + ph3 * x3          # (14)
        k = self._proportional_gain(s, s_rate)
        sigma = p.boundary_layer
        switching = saturation(s / sigma) if sigma > 0.0 else (math.copysign(1.0, s) if s else 0.0)
        u_ap = k * s + p.switching_gain * switching                 # (15), (23)-(24)
        u = u_eq + u_ap                                             # (16), (25)
        if c0 > 0.0 and (abs(u) < self.valve_limit or u * e1 < 0.0):
            self._error_integral += self.sample_period * e1         # frozen while it winds the clamp up
        if self.adaptive:
            delta = p.adaptation_dead_zone
            s_delta = s - delta * saturation(s / delta) if delta > 0.0 else s
            prediction = self._prediction_term(x1) if p.composite_gain > 0.0 else (0.0, 0.0, 0.0)
            self._adapt(*self._adaptation_filter(s_delta, psi), prediction)
        command = self._clamp(u)
        self._command_prev = command
        return ControlOutput(command, u, e1, s, s_rate, (ph1, ph2, ph3), k, u_eq, u_ap)

    def _sliding_rate(self, s: float) -> float:
        """ds/dt from a backward difference through a first-order low-pass."""
        if self._s_prev is not None:
            T = self.sample_period
            tau = getattr(self._params, "sliding_rate_time_constant", 0.0)
            raw = (s - self._s_prev) / T
            self._s_rate += T / (tau + T) * (raw - self._s_rate)
        self._s_prev = s
        return self._s_rate

    def _adaptation_filter(self, s: float, psi: tuple[float, float, float]) -> tuple[float, tuple]:
        """s and the regressors through one first-order low-pass (``adaptation_filter_hz``; 0: as given).

        Sensor noise reaches both s (through e3) and psi_1 (through c2 e3): their product in (19)
        has a mean ~ c2 var(e3) that drifts phi_hat_1 upwards.  The same low-pass on both keeps
        the tracking content and divides that bias by about filter bandwidth / noise bandwidth.
        """
        f = self._params.adaptation_filter_hz
        if f <= 0.0:
            return s, psi
        x = (s, *psi)
        if self._adaptation_inputs is None:
            self._adaptation_inputs = list(x)
        else:
            a = self.sample_period / (self.sample_period + 1.0 / (2.0 * math.pi * f))
            self._adaptation_inputs = [y + a * (v - y) for y, v in zip(self._adaptation_inputs, x)]
        y = self._adaptation_inputs
        return y[0], (y[1], y[2], y[3])

    def _prediction_term(self, x1: float) -> tuple[float, float, float]:
        """kappa (R phi_hat - Q) of composite adaptation (Slotine and Li, Applied Nonlinear
        Control, Sec. 8.8) from the prediction error of (9) on filtered signals.

        (9) reads u = phi_1 p^3 x1 + phi_2 p x1 + phi_3 p^2 x1 + d_t (p = d/dt).  H(p) =
        (lambda / (p + lambda))^4 (``prediction_filter_hz``) on both sides gives u_f = W_f phi +
        H d_t, W_f = (p^3 H x1, p H x1, p^2 H x1) read off the four stages z1..z4 of H x1 as
        binomial differences (p H = lambda (z3 - z4), ...): one signal, no derivative taken.
        d_t is predicted as d_hat_0 + d_hat_1 H sin(x1) (adapted here). With the extended
        regressor w = (W_f, 1, H sin x1) and m = 1 + nu |W_f|^2, R and Q are the means of
        w w^T / m and w u_f / m over ``prediction_memory`` (Kreisselmeier's integral cost); a
        memory of 0 gives R phi_hat - Q = w eps / m, eps = w^T (phi_hat, d_hat) - u_f.  Each
        filter stage is integrated by the trapezoid, fed with its input's mean over the sample
        interval: the previous clamped command for u (it was held), the end samples' mean else.
        """
        p = self._params
        y = self._prediction_inputs       # stages of x1, of u, of sin(x1); last x1, last sin(x1)
        u, sin_x1 = self._command_prev, math.sin(x1)
        if y is None:
            y = self._prediction_inputs = [x1] * 4 + [u] * 4 + [sin_x1] * 4 + [x1, sin_x1]
            self._prediction_memory = [0.0] * 30                 # R (5 x 5, row-major), then Q
        else:
            b = math.pi * p.prediction_filter_hz * self.sample_period    # lambda T / 2
            for first, mean in ((0, 0.5 * (x1 + y[12])), (4, u), (8, 0.5 * (sin_x1 + y[13]))):
                for i in range(first, first + 4):
                    previous = y[i]
                    y[i] = ((1.0 - b) * previous + 2.0 * b * mean) / (1.0 + b)
                    mean = 0.5 * (y[i] + previous)
            y[12], y[13] = x1, sin_x1
        lam = 2.0 * math.pi * p.prediction_filter_hz
        w = (lam ** 3 * (y[0] - 3.0 * y[1] + 3.0 * y[2] - y[3]), lam * (y[2] - y[3]),
             lam ** 2 * (y[1] - 2.0 * y[2] + y[3]), 1.0, y[11])
        m = 1.0 + p.prediction_normalization * (w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        a = self.sample_period / (self.sample_period + p.prediction_memory)
        memory = self._prediction_memory
        for i in range(5):
            for j in range(5):
                memory[5 * i + j] += a * (w[i] * w[j] / m - memory[5 * i + j])
            memory[25 + i] += a * (w[i] * y[7] / m - memory[25 + i])
        estimate = (*self.phi_hat, *self.disturbance_hat)
        rates = [p.composite_gain * (sum(memory[5 * i + j] * estimate[j] for j in range(5)) - memory[25 + i])
                 for i in range(5)]
        if p.prediction_disturbance_gain > 0.0 and math.isfinite(rates[3]) and math.isfinite(rates[4]):
            for i in (3, 4):
                self.disturbance_hat[i - 3] -= self.sample_period * p.prediction_disturbance_gain * rates[i]
        return rates[0], rates[1], rates[2]

    def _adapt(self, s: float, regressors: tuple[float, float, float],
               prediction: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Adaptive law (19) under the projection (21), integrated over one sample (Euler).

        With leakage and the composite term: d phi_hat_i/dt = gamma_i (s psi_i - prediction_i)
        - (sigma + nu |s|) (phi_hat_i - phi_i(0)), sigma-modification (sigma =
        ``sigma_modification``), e-modification (nu = ``e_modification``) and ``prediction`` from
        :meth:`_prediction_term`; all 0 give (19) as printed.
        """
        p = self._params
        T = self.sample_period
        bounds = ((p.phi_1_min, p.phi_1_max), (p.phi_2_min, p.phi_2_max), (p.phi_3_min, p.phi_3_max))
        initial = (p.phi_1_initial, p.phi_2_initial, p.phi_3_initial)
        leak = p.sigma_modification + p.e_modification * abs(s)
        gammas = (p.gamma_1, p.gamma_2, p.gamma_3)
        for i, (lo, hi) in enumerate(bounds):
            value = self.phi_hat[i]
            rate = gammas[i] * s * regressors[i] - gammas[i] * prediction[i] - leak * (value - initial[i])
            if not math.isfinite(rate):
                continue                                            # never let a NaN/inf into phi_hat
            if (value >= hi and rate > 0.0) or (value <= lo and rate < 0.0):
                continue                                            # (21): stop at the bound
            self.phi_hat[i] = min(max(value + T * rate, lo), hi)
