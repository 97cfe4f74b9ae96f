"""Desired trajectories theta_d with analytic derivatives up to the third (Assumption 1).

The control law needs the third derivative of theta_d where (12), (14), (16), (19) and (25)
print the second: with e_3 = ddtheta_d - x3, de_3/dt = dddtheta_d - dx3.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from .params import ReferenceParameters

DEG = math.pi / 180.0


@dataclass(frozen=True)
class ReferenceSample:
    """theta_d and its first three time derivatives at one instant."""

    angle: float
    velocity: float
    acceleration: float
    jerk: float


class Trajectory(Protocol):
    def sample(self, t: float) -> ReferenceSample: ...


class SumOfSines:
    """theta_d = offset + sum_i A_i sin(w_i t + p_i); the paper's case is one sine."""

    def __init__(self, amplitudes: list[float], frequencies_hz: list[float], phases: list[float],
                 offset: float = 0.0):
        if not len(amplitudes) == len(frequencies_hz) == len(phases):
            raise ValueError("amplitudes, frequencies_hz and phases must have equal length")
        self._terms = [(a, 2.0 * math.pi * f, p) for a, f, p in zip(amplitudes, frequencies_hz, phases)]
        self._offset = offset

    def sample(self, t: float) -> ReferenceSample:
        th, d1, d2, d3 = self._offset, 0.0, 0.0, 0.0
        for a, w, p in self._terms:
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            th += a * s
            d1 += a * w * c
            d2 -= a * w * w * s
            d3 -= a * w * w * w * c
        return ReferenceSample(th, d1, d2, d3)


class FourierSeries:
    """theta_d = a_0 + sum_n (a_n cos(n w t) + b_n sin(n w t)), w = 2 pi / period."""

    def __init__(self, mean: float, cosines: list[float], sines: list[float], period: float):
        self._mean, self._a, self._b = mean, cosines, sines
        self._w = 2.0 * math.pi / period

    def sample(self, t: float) -> ReferenceSample:
        th, d1, d2, d3 = self._mean, 0.0, 0.0, 0.0
        for n, (a, b) in enumerate(zip(self._a, self._b), start=1):
            w = n * self._w
            c, s = math.cos(w * t), math.sin(w * t)
            th += a * c + b * s
            d1 += w * (-a * s + b * c)
            d2 += -w * w * (a * c + b * s)
            d3 += w ** 3 * (a * s - b * c)
        return ReferenceSample(th, d1, d2, d3)


class SmoothStep:
    """From ``start`` to ``end`` over ``duration`` from ``t0``: 7th-order polynomial, C3 (jerk continuous)."""

    def __init__(self, start: float, end: float, t0: float, duration: float):
        if duration <= 0.0:
            raise ValueError("duration must be positive")
        self._a, self._h, self._t0, self._T = start, end - start, t0, duration

    def sample(self, t: float) -> ReferenceSample:
        tau = (t - self._t0) / self._T
        if tau <= 0.0:
            return ReferenceSample(self._a, 0.0, 0.0, 0.0)
        if tau >= 1.0:
            return ReferenceSample(self._a + self._h, 0.0, 0.0, 0.0)
        # s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7: s' s'' s''' vanish at both ends.
        t2, t3 = tau * tau, tau ** 3
        s = t3 * tau * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
        s1 = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
        s2 = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
        s3 = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
        T = self._T
        return ReferenceSample(self._a + self._h * s, self._h * s1 / T, self._h * s2 / T ** 2,
                               self._h * s3 / T ** 3)


# Hip flexion over one stride (positive = flexion), a smooth fit with the shape of normal walking:
# about +25 deg at heel strike, about -10 deg at terminal stance.
GAIT_MEAN_DEG = 8.0
GAIT_COSINES_DEG = [16.0, 2.5, -1.0]
GAIT_SINES_DEG = [-6.0, -2.0, 0.5]
#: max |hip flexion| of that curve (deg, gait_scale 1), sampled at 0.1 % of a stride.
GAIT_PEAK_DEG = max(abs(FourierSeries(GAIT_MEAN_DEG, GAIT_COSINES_DEG, GAIT_SINES_DEG, 1.0).sample(i / 1000).angle)
                    for i in range(1000))


def peak_angle_bound_deg(p: ReferenceParameters) -> float:
    """An upper bound of |theta_d| (deg) for ``p``: |offset_deg| plus the peak of the kind it names."""
    if p.kind == "sine":
        peak = p.amplitude_deg
    elif p.kind == "step":
        peak = max(abs(p.step_from_deg), abs(p.step_to_deg))      # the polynomial does not overshoot
    elif p.kind == "gait":
        peak = p.gait_scale * GAIT_PEAK_DEG
    elif p.kind == "sines":
        peak = sum(map(abs, p.sines_amplitudes_deg))
    else:
        raise ValueError(f"unknown trajectory kind {p.kind!r}")
    return abs(p.offset_deg) + peak


def trajectory_from_params(p: ReferenceParameters) -> Trajectory:
    """The trajectory that ``p.kind`` names, with ``offset_deg`` added."""
    off = p.offset_deg * DEG
    if p.kind == "sine":
        return SumOfSines([p.amplitude_deg * DEG], [p.frequency_hz], [0.0], off)
    if p.kind == "step":
        return SmoothStep(p.step_from_deg * DEG + off, p.step_to_deg * DEG + off, p.step_start, p.step_duration)
    if p.kind == "gait":
        k = p.gait_scale * DEG
        return FourierSeries(GAIT_MEAN_DEG * k + off, [a * k for a in GAIT_COSINES_DEG],
                             [b * k for b in GAIT_SINES_DEG], p.gait_period)
    if p.kind == "sines":
        return SumOfSines([a * DEG for a in p.sines_amplitudes_deg], list(p.sines_frequencies_hz),
                          list(p.sines_phases), off)
    raise ValueError(f"unknown trajectory kind {p.kind!r}")


#: Peak of d/dtau of the 7th-order smooth step s(tau) above (at tau = 1/2): 35/16.
SMOOTH_STEP_PEAK_SLOPE = 35.0 / 16.0


class JoinedReference:
    """theta_d as a controller tracks it: joined where the joint is (after a start or a fault).

    :meth:`join` with the estimate (x1, x2) at time t0 more than ``threshold`` (rad) off the
    reference (theta_d(t0), or the blend in progress) starts a blend r(t) = theta_d(t) + e(tau), tau = (t - t0) / T, where the offset
    e(tau) = (1 - tau)^4 p(tau), p cubic, starts at (x1 - theta_d, x2 - dtheta_d) (that clipped to
    +-``velocity``; its acceleration and jerk at 0) and vanishes with its first three derivatives
    at tau = 1: r starts where the joint is, at its speed, never steps, and reaches theta_d
    C3-smoothly.  T = max(``duration``, 35/16 |x1 - theta_d| / ``velocity``), so the angle offset
    fades at most at ``velocity``.  Otherwise (and with ``duration`` 0) :meth:`sample` is theta_d.
    x3 is not matched: the filter's acceleration is its noisiest estimate, and its term grows
    with T^2 (a 10 rad/s^2 error moved a 1.3 s blend by 24 deg).
    """

    def __init__(self, trajectory: Trajectory, duration: float, velocity: float, threshold: float):
        self.trajectory = trajectory
        self.duration, self.velocity, self.threshold = float(duration), float(velocity), float(threshold)
        self._t0 = self._T = 0.0
        self._coeffs: list[float] | None = None      # e(tau), ascending powers, while blending
        self.joins = 0

    @classmethod
    def from_params(cls, p: ReferenceParameters) -> "JoinedReference":
        """The trajectory ``p`` names, with its ``rejoin_*`` parameters."""
        return cls(trajectory_from_params(p), p.rejoin_time, p.rejoin_velocity, p.rejoin_threshold_deg * DEG)

    @property
    def blending(self) -> bool:
        return self._coeffs is not None

    def join(self, t0: float, angle: float, velocity: float) -> bool:
        """Join the joint's estimated angle and velocity at ``t0``; whether a blend started.

        Within ``threshold`` of what is commanded (theta_d, or a blend in progress) that goes on:
        the reference steps only to where the joint is."""
        if self.duration <= 0.0 or abs(angle - self.sample(t0).angle) <= self.threshold:
            return False
        ref = self.trajectory.sample(t0)
        d0 = angle - ref.angle
        T = max(self.duration, SMOOTH_STEP_PEAK_SLOPE * abs(d0) / self.velocity)
        e0 = d0
        e1 = min(max(velocity - ref.velocity, -self.velocity), self.velocity) * T      # d e / d tau at 0
        # p = e(tau) (1 - tau)^-4 to third order: (1 - tau)^-4 = 1 + 4 tau + 10 tau^2 + 20 tau^3 + ...
        p = (e0, e1 + 4.0 * e0, 4.0 * e1 + 10.0 * e0, 10.0 * e1 + 20.0 * e0)
        quartic = (1.0, -4.0, 6.0, -4.0, 1.0)
        coeffs = [0.0] * 8
        for i, a in enumerate(p):
            for j, b in enumerate(quartic):
                coeffs[i + j] += a * b
        self._t0, self._T, self._coeffs = t0, T, coeffs
        self.joins += 1
        return True

    def cancel(self) -> None:
        """No blend: theta_d from now on."""
        self._coeffs = None

    def sample(self, t: float) -> ReferenceSample:
        ref = self.trajectory.sample(t)
        if self._coeffs is None:
            return ref
        tau = (t - self._t0) / self._T
        if tau >= 1.0:
            self._coeffs = None
            return ref
        tau = max(tau, 0.0)
        c = self._coeffs
        d = [0.0, 0.0, 0.0, 0.0]                 # e and its first three tau-derivatives (Horner)
        for n in range(7, -1, -1):
            d[3] = d[3] * tau + d[2]
            d[2] = d[2] * tau + d[1]
            d[1] = d[1] * tau + d[0]
            d[0] = d[0] * tau + c[n]
        T = self._T
        return ReferenceSample(ref.angle + d[0], ref.velocity + d[1] / T, ref.acceleration + 2.0 * d[2] / T ** 2,
                               ref.jerk + 6.0 * d[3] / T ** 3)
