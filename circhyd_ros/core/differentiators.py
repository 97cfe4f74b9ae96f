"""The "stable filter and differential" of Sec. III-A: x1, x2, x3 from the sampled angle.

Two estimators with one interface (``reset``, ``update(measurement) -> StateEstimate``):

* :class:`TrackingFilter`, linear and third order: a predictor-corrector on the triple
  integrator (an alpha-beta-gamma filter) whose three error poles sit at exp(-2 pi f T).  It is
  of type 3, so a trajectory with constant second derivative is followed without lag; the
  error grows only with the jerk, as (jerk / (2 pi f)^3).
* :class:`LevantDifferentiator`, Levant's second-order robust exact differentiator, exact in
  finite time for an angle whose third derivative is bounded by L.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .params import FilterParameters


@dataclass(frozen=True)
class StateEstimate:
    """x1, x2, x3 of (9): angle, angular velocity, angular acceleration estimates."""

    angle: float
    velocity: float
    acceleration: float


def tracking_filter_gains(sample_period: float, bandwidth_hz: float) -> tuple[float, float, float]:
    """Corrector gains K placing the eigenvalues of (I - K H) F at exp(-2 pi f T) (Ackermann)."""
    T = sample_period
    F = np.array([[1.0, T, 0.5 * T * T], [0.0, 1.0, T], [0.0, 0.0, 1.0]])
    H = np.array([[1.0, 0.0, 0.0]])
    pole = math.exp(-2.0 * math.pi * bandwidth_hz * T)
    # Observability matrix of the pair (F, H F) and the desired characteristic polynomial at F.
    O = np.vstack([H @ F, H @ F @ F, H @ F @ F @ F])
    coeffs = np.poly([pole] * 3)
    char_F = coeffs[0] * F @ F @ F + coeffs[1] * F @ F + coeffs[2] * F + coeffs[3] * np.eye(3)
    # (I - K H) F = A - K C with A = F, C = H F: Ackermann's observer formula K = phi(A) O^-1 e3.
    K = char_F @ np.linalg.solve(O, np.array([0.0, 0.0, 1.0]))
    return float(K[0]), float(K[1]), float(K[2])


class TrackingFilter:
    """Linear third-order tracking filter (see the module docstring)."""

    def __init__(self, sample_period: float, params: FilterParameters | None = None):
        self._T = float(sample_period)
        self.set_params(params or FilterParameters())
        self.reset()

    def set_params(self, params: FilterParameters) -> None:
        """New bandwidth from the next sample; the state carries over."""
        self._params = params.validated()
        self._k = tracking_filter_gains(self._T, self._params.bandwidth_hz)

    @property
    def gains(self) -> tuple[float, float, float]:
        """The correction gains (k_0, k_1, k_2) applied to the innovation."""
        return self._k

    def reset(self) -> None:
        """Forget the state; the next measurement initialises the angle, with zero rates."""
        self._z: list[float] | None = None

    def update(self, measurement: float) -> StateEstimate:
        if self._z is None:
            self._z = [measurement, 0.0, 0.0]
        else:
            T = self._T
            a, v, c = self._z
            a, v = a + T * v + 0.5 * T * T * c, v + T * c          # predict
            r = measurement - a                                    # innovation
            k0, k1, k2 = self._k
            self._z = [a + k0 * r, v + k1 * r, c + k2 * r]         # correct
        return StateEstimate(*self._z)


class LevantDifferentiator:
    """Second-order robust exact differentiator (Levant 2003), explicit Euler sub-steps.

    dz0 = -2.0 L^(1/3) |z0 - f|^(2/3) sgn(z0 - f) + z1
    dz1 = -1.5 L^(1/2) |z1 - dz0|^(1/2) sgn(z1 - dz0) + z2
    dz2 = -1.1 L sgn(z2 - dz1)
    """

    LAMBDAS = (1.1, 1.5, 2.0)

    def __init__(self, sample_period: float, params: FilterParameters | None = None):
        self._T = float(sample_period)
        self.set_params(params or FilterParameters())
        self.reset()

    def set_params(self, params: FilterParameters) -> None:
        self._params = params.validated()
        L = self._params.levant_lipschitz
        l0, l1, l2 = self.LAMBDAS
        self._g = (l2 * L ** (1.0 / 3.0), l1 * L ** 0.5, l0 * L)
        self._h = self._T / self._params.levant_substeps

    @property
    def gains(self) -> tuple[float, float, float]:
        """(2.0 L^(1/3), 1.5 L^(1/2), 1.1 L): the gains of the three equations above."""
        return self._g

    @property
    def substep(self) -> float:
        """The Euler sub-step h (s): the sample period over ``levant_substeps``."""
        return self._h

    def reset(self) -> None:
        self._z: list[float] | None = None

    def update(self, measurement: float) -> StateEstimate:
        if self._z is None:
            self._z = [measurement, 0.0, 0.0]
            return StateEstimate(*self._z)
        z0, z1, z2 = self._z
        g0, g1, g2 = self._g
        h = self._h
        for _ in range(self._params.levant_substeps):
            e0 = z0 - measurement
            v0 = -g0 * abs(e0) ** (2.0 / 3.0) * math.copysign(1.0, e0) + z1
            e1 = z1 - v0
            v1 = -g1 * math.sqrt(abs(e1)) * math.copysign(1.0, e1) + z2
            e2 = z2 - v1
            v2 = -g2 * math.copysign(1.0, e2) if e2 != 0.0 else 0.0
            z0, z1, z2 = z0 + h * v0, z1 + h * v1, z2 + h * v2
        self._z = [z0, z1, z2]
        # Output the derivative estimates as the differentiator's own rates (z1, z2 ~ f', f'').
        return StateEstimate(z0, z1, z2)


def make_differentiator(sample_period: float, params: FilterParameters):
    """The estimator that ``params.method`` names."""
    if params.method == "tracking":
        return TrackingFilter(sample_period, params)
    if params.method == "levant":
        return LevantDifferentiator(sample_period, params)
    raise ValueError(f"unknown filter method {params.method!r}")
