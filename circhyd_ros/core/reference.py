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

    @property
    def offset(self) -> float:
        return self._offset

    @property
    def terms(self) -> tuple[tuple[float, float, float], ...]:
        """(amplitude, angular frequency in rad/s, phase) of each sine."""
        return tuple(self._terms)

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

    @property
    def mean(self) -> float:
        return self._mean

    @property
    def cosines(self) -> tuple[float, ...]:
        return tuple(self._a)

    @property
    def sines(self) -> tuple[float, ...]:
        return tuple(self._b)

    @property
    def angular_frequency(self) -> float:
        """w = 2 pi / period (rad/s)."""
        return self._w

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

    @property
    def start(self) -> float:
        return self._a

    @property
    def height(self) -> float:
        """end - start."""
        return self._h

    @property
    def t0(self) -> float:
        return self._t0

    @property
    def duration(self) -> float:
        return self._T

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

    :meth:`join` with the estimated angle x1 at time t0 more than ``threshold`` (rad) off the
    reference (theta_d(t0), or the blend in progress) starts a blend r = theta_d + e, the offset e
    a :class:`SmoothStep` from x1 - theta_d(t0) to 0 over T from t0: r steps only to where the
    joint is, stays between the joint's angle and theta_d (the offset falls monotonically) and
    reaches theta_d C3-smoothly.  T = max(``duration``, 35/16 |x1 - theta_d| / ``velocity``), so
    the offset fades at most at ``velocity``.  Otherwise (and with ``duration`` 0) :meth:`sample`
    is theta_d.  x2 and x3 are not matched: their terms grow with T and T^2 and move the blend
    beyond the joint (measured in the real-time graph: up to 180 deg with x3; 0.21 x2 T with x2).
    """

    def __init__(self, trajectory: Trajectory, duration: float, velocity: float, threshold: float):
        self.trajectory = trajectory
        self.duration, self.velocity, self.threshold = float(duration), float(velocity), float(threshold)
        self._offset: SmoothStep | None = None      # while blending, until _end
        self._end = 0.0
        self.joins = 0

    @classmethod
    def from_params(cls, p: ReferenceParameters) -> "JoinedReference":
        """The trajectory ``p`` names, with its ``rejoin_*`` parameters."""
        return cls(trajectory_from_params(p), p.rejoin_time, p.rejoin_velocity, p.rejoin_threshold_deg * DEG)

    @property
    def blending(self) -> bool:
        return self._offset is not None

    def join(self, t0: float, angle: float) -> bool:
        """Join the joint's estimated angle at ``t0``; whether a blend started.

        Within ``threshold`` of what is commanded (theta_d, or a blend in progress) that goes on:
        the reference steps only to where the joint is."""
        if self.duration <= 0.0 or abs(angle - self.sample(t0).angle) <= self.threshold:
            return False
        d0 = angle - self.trajectory.sample(t0).angle
        T = max(self.duration, SMOOTH_STEP_PEAK_SLOPE * abs(d0) / self.velocity)
        self._offset = SmoothStep(d0, 0.0, t0, T)
        self._end = t0 + T
        self.joins += 1
        return True

    def sample(self, t: float) -> ReferenceSample:
        ref = self.trajectory.sample(t)
        if self._offset is None:
            return ref
        if t >= self._end:
            self._offset = None
            return ref
        e = self._offset.sample(t)
        return ReferenceSample(ref.angle + e.angle, ref.velocity + e.velocity, ref.acceleration + e.acceleration,
                               ref.jerk + e.jerk)
