"""The Lyapunov function (17) along closed-loop runs on the exact model (9).

V = phi_1 s^2 / 2 + sum_i (phi_i - phi_hat_i)^2 / (2 gamma_i).  With (16) and (19), (20) gives
dV/dt = -k s^2 - eta s sat(s/sigma) <= 0 for the model (9) without disturbance.  The run here
is that situation as exactly as a sampled controller allows: ReducedPlant(disturbance=False)
(RK4, error ~1e-12 per step), its exact states x1, x2, x3 fed to the controller (no sensor, no
filter), no computation delay, 0.1 ms samples, no saturation, projection bounds wide.

Why V may still rise a little, and by how much
----------------------------------------------
The controller holds u over a sample and integrates (19) by Euler.  With g = phi_1 ds/dt at the
start of sample k (held u),

    V_(k+1) - V_k = D_k + (T^2 / 2) (g^2 / phi_1 + s dg/dt + sum_i gamma_i psi_i^2) + O(T^3),

with D_k = -T (k s^2 + eta s sat(s/sigma)) <= 0 the sampled (20).  The second-order term is not
sign-definite: s dg/dt, dominated by phi_2 x3 s (the plant keeps accelerating while u is held),
is the zero-order hold's half-sample lag.  Measured on these runs it makes V rise by up to
~1e-6 relative per step, so neither a zero tolerance nor a relative 1e-9 per step holds.  The
check therefore allows, per step,

    tol_k = 2 * (T^2 / 2) (g^2 / phi_1 + |s dg/dt| + sum_i gamma_i psi_i^2) + 1e-12 V_k,

the factor 2 covering the O(T^3) rest (T w_n = 0.06, T lambda_s = 0.1 here) and 1e-12 V the
rounding of V's sum.  A controller with the paper's printed regressor (second instead of third
derivative of theta_d) adds s phi_1 (d3theta_d - d2theta_d) to dV/dt: first order in T, so with
a reference whose jerk is large (16 Hz; the error's ratio to the hold term is about
2 w / (w_n^2 T) ~ 6) it breaks the bound many times.  So does a sign-flipped adaptation law.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from circhyd_ros.core.control.afsmc import Afsmc, AfsmcParameters
from circhyd_ros.core.control.asmc import Asmc, AsmcParameters
from circhyd_ros.core.control.base import saturation
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.params import TimingParameters
from circhyd_ros.core.plant import ReducedPlant
from circhyd_ros.core.reference import ReferenceSample, SumOfSines

T = 1.0e-4
C1, C2 = 3600.0, 120.0                   # double pole of the surface at 60 rad/s
ETA, SIGMA = 1.0e-3, 1.0
GAMMA = (1.0e-11, 0.3, 5.0e-7)
AMPLITUDE, FREQUENCY = 0.005, 16.0       # rad, Hz
DURATION = 0.5


def adaptive_params(cls, phi):
    common = dict(c1=C1, c2=C2, switching_gain=ETA, boundary_layer=SIGMA,
                  gamma_1=GAMMA[0], gamma_2=GAMMA[1], gamma_3=GAMMA[2], adaptation_dead_zone=0.0,
                  integral_gain=0.0, adaptation_filter_hz=0.0, e_modification=0.0)   # (19) as printed
    for i, value in enumerate(phi, start=1):   # start at half the truth, bounds two decades wide
        common.update({f"phi_{i}_initial": 0.5 * value, f"phi_{i}_min": value / 100.0,
                       f"phi_{i}_max": min(value * 100.0, 10.0)})
    if cls is AsmcParameters:
        return AsmcParameters(**common, proportional_gain=2.0e-4).validated()
    return AfsmcParameters(**common, sliding_surface_scale=50.0, sliding_rate_scale=5000.0,
                           gain_min=1.0e-4, gain_max=4.0e-4, sliding_rate_time_constant=2.0e-3).validated()


class SecondDerivativeRegressor(Asmc):
    """The regressor printed in (14), (16), (19): d2theta_d instead of d3theta_d."""

    def update(self, estimate, reference):
        r = reference
        return super().update(estimate, ReferenceSample(r.angle, r.velocity, r.acceleration, r.acceleration))


class FlippedAdaptation(Asmc):
    """(19) with the wrong sign."""

    def _adapt(self, s, regressors, *prediction):
        super()._adapt(-s, regressors, *prediction)


def lyapunov_run(controller_cls, params_cls, plant_params):
    plant = ReducedPlant(plant_params(valve_limit=100.0), TimingParameters(sample_period=T, computation_delay=0.0),
                         disturbance=False)
    phi = (plant.phi.phi_1, plant.phi.phi_2, plant.phi.phi_3)
    params = adaptive_params(params_cls, phi)
    ctrl = controller_cls(params, T, 100.0)
    w = 2.0 * math.pi * FREQUENCY
    trajectory = SumOfSines([AMPLITUDE], [FREQUENCY], [0.0])
    n = int(round(DURATION / T))
    V, D, tol = np.empty(n), np.empty(n), np.empty(n)
    for k in range(n):
        t = k * T
        x1, x2, x3 = plant.states
        r = trajectory.sample(t)
        snap = AMPLITUDE * w ** 4 * math.sin(w * t)
        out = ctrl.update(StateEstimate(x1, x2, x3), r)
        assert out.command == out.unsaturated, "the run must not saturate"
        s, u, kp = out.sliding_surface, out.command, out.proportional_gain
        e2, e3 = r.velocity - x2, r.acceleration - x3
        regressor = C1 * e2 + C2 * e3 + r.jerk
        psi = (s * regressor, s * x2, s * x3)
        dx3 = (-phi[1] * x2 - phi[2] * x3 + u) / phi[0]            # (9), u held
        g = phi[0] * (regressor - dx3)                              # phi_1 ds/dt
        dg = phi[0] * (C1 * (r.acceleration - x3) + C2 * (r.jerk - dx3) + snap) + phi[1] * x3 + phi[2] * dx3
        V[k] = 0.5 * phi[0] * s * s + sum((phi[i] - out.phi_hat[i]) ** 2 / (2.0 * GAMMA[i]) for i in range(3))
        D[k] = -T * (kp * s * s + ETA * s * saturation(s / SIGMA))
        tol[k] = 2.0 * 0.5 * T * T * (g * g / phi[0] + abs(s * dg) + sum(GAMMA[i] * psi[i] ** 2 for i in range(3)))
        tol[k] += 1.0e-12 * V[k]
        plant.step(u)
    return V, D, tol, ctrl, params, phi


@pytest.mark.parametrize("controller_cls, params_cls", [(Asmc, AsmcParameters), (Afsmc, AfsmcParameters)])
def test_v_never_increases_beyond_the_sampling_remainder(controller_cls, params_cls, plant_params):
    V, D, tol, ctrl, params, phi = lyapunov_run(controller_cls, params_cls, plant_params)
    dV = np.diff(V)
    assert np.all(dV <= tol[:-1]), f"worst step {np.max(dV / tol[:-1]):.3g} x tolerance"
    # sharper: (20) itself, D_k <= 0, holds up to the same remainder
    assert np.all(dV - D[:-1] <= tol[:-1])
    # the remainder is real: V is not monotonic to 1e-9 relative per step
    assert np.max(dV / V[:-1]) > 1.0e-9
    # the adaptation matters: V is dominated by the phi errors and falls, the estimates move
    assert V[-1] < 0.5 * V[0]
    assert abs(ctrl.phi_hat[1] / phi[1] - 0.5) > 0.3
    assert abs(ctrl.phi_hat[2] / phi[2] - 0.5) > 0.1
    for i in range(3):   # far from the projection bounds: (21) never acted
        assert getattr(params, f"phi_{i + 1}_min") * 2 < ctrl.phi_hat[i] < getattr(params, f"phi_{i + 1}_max") / 2


@pytest.mark.parametrize("wrong", [SecondDerivativeRegressor, FlippedAdaptation])
def test_the_same_check_catches_a_wrong_controller(wrong, plant_params):
    V, D, tol, ctrl, params, phi = lyapunov_run(wrong, AsmcParameters, plant_params)
    dV = np.diff(V)
    violations = dV > tol[:-1]
    assert violations.sum() > 50
    assert np.max(dV / tol[:-1]) > 5.0
