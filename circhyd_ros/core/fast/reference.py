"""The trajectories of :mod:`circhyd_ros.core.reference` sampled into an array by Numba kernels.

:func:`reference_array` gives theta_d and its three derivatives at t_k = k T, the values each
trajectory's ``sample(t_k)`` gives, read from the trajectory object's own coefficients.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..reference import FourierSeries, SmoothStep, SumOfSines, Trajectory


@njit(cache=True)
def _sum_of_sines(out, T, offset, terms):
    for k in range(out.shape[0]):
        t = k * T
        th, d1, d2, d3 = offset, 0.0, 0.0, 0.0
        for i in range(terms.shape[0]):
            a, w, p = terms[i, 0], terms[i, 1], terms[i, 2]
            s, c = math.sin(w * t + p), math.cos(w * t + p)
            th += a * s
            d1 += a * w * c
            d2 -= a * w * w * s
            d3 -= a * w * w * w * c
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = th, d1, d2, d3


@njit(cache=True)
def _fourier_series(out, T, mean, a_n, b_n, w0):
    for k in range(out.shape[0]):
        t = k * T
        th, d1, d2, d3 = mean, 0.0, 0.0, 0.0
        for i in range(a_n.shape[0]):
            a, b = a_n[i], b_n[i]
            w = (i + 1) * w0
            c, s = math.cos(w * t), math.sin(w * t)
            th += a * c + b * s
            d1 += w * (-a * s + b * c)
            d2 += -w * w * (a * c + b * s)
            d3 += w ** 3 * (a * s - b * c)
        out[k, 0], out[k, 1], out[k, 2], out[k, 3] = th, d1, d2, d3


@njit(cache=True)
def _smooth_step(out, T, start, height, t0, duration):
    for k in range(out.shape[0]):
        tau = (k * T - t0) / duration
        if tau <= 0.0:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = start, 0.0, 0.0, 0.0
            continue
        if tau >= 1.0:
            out[k, 0], out[k, 1], out[k, 2], out[k, 3] = start + height, 0.0, 0.0, 0.0
            continue
        t2, t3 = tau * tau, tau ** 3
        s = t3 * tau * (35.0 - 84.0 * tau + 70.0 * t2 - 20.0 * t3)
        s1 = t3 * (140.0 - 420.0 * tau + 420.0 * t2 - 140.0 * t3)
        s2 = t2 * (420.0 - 1680.0 * tau + 2100.0 * t2 - 840.0 * t3)
        s3 = tau * (840.0 - 5040.0 * tau + 8400.0 * t2 - 4200.0 * t3)
        out[k, 0], out[k, 1] = start + height * s, height * s1 / duration
        out[k, 2], out[k, 3] = height * s2 / duration ** 2, height * s3 / duration ** 3


def reference_array(trajectory: Trajectory, sample_period: float, samples: int) -> np.ndarray:
    """samples x 4: theta_d, its velocity, acceleration and jerk at k * sample_period."""
    out = np.empty((samples, 4))
    T = sample_period
    if isinstance(trajectory, SumOfSines):
        _sum_of_sines(out, T, float(trajectory.offset), np.array(trajectory.terms, dtype=float).reshape(-1, 3))
    elif isinstance(trajectory, FourierSeries):
        _fourier_series(out, T, float(trajectory.mean), np.array(trajectory.cosines, dtype=float),
                        np.array(trajectory.sines, dtype=float), float(trajectory.angular_frequency))
    elif isinstance(trajectory, SmoothStep):
        _smooth_step(out, T, float(trajectory.start), float(trajectory.height), float(trajectory.t0),
                     float(trajectory.duration))
    else:       # any other trajectory: its own sample()
        for k in range(samples):
            r = trajectory.sample(k * T)
            out[k] = r.angle, r.velocity, r.acceleration, r.jerk
    return out
