"""The nonlinear plant (1)-(8) of :mod:`circhyd_ros.core.plant` as Numba kernels.

The same RK4 sub-step, pressure clamps, stiffness check and input timing as
:meth:`~circhyd_ros.core.plant.NonlinearPlant.step`, on a float array of the plant's constants.
Those constants are the reference plant's own, :func:`~circhyd_ros.core.plant.equation_constants`
(:func:`plant_constants`), so that they have one home.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..params import PlantParameters
from ..plant import equation_constants

#: Names of the constants of :func:`equation_constants` the kernels use, in the order of the array.
CONSTANT_NAMES = ("orifice", "d2", "ps", "pt", "beta", "ar1", "ar2", "v10", "v20", "ci", "ce", "btr2",
                  "inv_j", "mgl", "tau_0", "tau_a", "w_d", "friction", "f_c", "f_s", "v_s", "v_tanh",
                  "stop_min", "stop_max", "k_stop", "b_stop", "kv", "servo", "wn2", "two_zeta_wn", "leak",
                  "v1_min", "v2_min", "root_delta")
(ORIFICE, D2, PS, PT, BETA, AR1, AR2, V10, V20, CI, CE, BTR2, INV_J, MGL, TAU_0, TAU_A, W_D, FRICTION, F_C,
 F_S, V_S, V_TANH, STOP_MIN, STOP_MAX, K_STOP, B_STOP, KV, SERVO, WN2, TWO_ZETA_WN, LEAK, V1_MIN, V2_MIN,
 ROOT_DELTA) = range(len(CONSTANT_NAMES))


def plant_constants(p: PlantParameters) -> np.ndarray:
    """The constants of (1)-(8) for ``p``, those the reference plant integrates."""
    values = equation_constants(p.validated())
    return np.array([float(values[name]) for name in CONSTANT_NAMES])


@njit(cache=True)
def load_torque(c, theta, omega, t):
    """T_l of (7): payload gravity, disturbance, friction and end-stop contact."""
    torque = c[MGL] * math.sin(theta) + c[TAU_0]
    if c[TAU_A] != 0.0:
        torque += c[TAU_A] * math.sin(c[W_D] * t)
    if c[FRICTION] != 0.0:
        torque += (c[F_C] + c[F_S] * math.exp(-(omega / c[V_S]) ** 2)) * math.tanh(omega / c[V_TANH])
    if theta > c[STOP_MAX]:
        torque += c[K_STOP] * (theta - c[STOP_MAX]) + (c[B_STOP] * omega if omega > 0.0 else 0.0)
    elif theta < c[STOP_MIN]:
        torque += c[K_STOP] * (theta - c[STOP_MIN]) + (c[B_STOP] * omega if omega < 0.0 else 0.0)
    return torque


@njit(cache=True)
def _clip_pressure(c, p):
    return c[PS] if p > c[PS] else (c[PT] if p < c[PT] else p)


@njit(cache=True)
def derivatives(c, theta, omega, p1, p2, xv, t):
    """d/dt of (theta, omega, P_1, P_2): orifice law (1), continuity (5), rotation (7)."""
    ps, pt = c[PS], c[PT]
    p1 = _clip_pressure(c, p1)
    p2 = _clip_pressure(c, p2)
    k = c[ORIFICE] * xv
    if xv >= 0.0:
        dp_a, dp_b = ps - p1, p2 - pt
    else:
        dp_a, dp_b = p1 - pt, ps - p2
    d2 = c[D2]
    q1 = k * dp_a / math.sqrt(math.sqrt(dp_a * dp_a + d2))
    q2 = k * dp_b / math.sqrt(math.sqrt(dp_b * dp_b + d2))
    q_int = c[CI] * (p1 - p2)
    ar1, ar2, beta, ce = c[AR1], c[AR2], c[BETA], c[CE]
    dp1 = beta / (c[V10] + ar1 * theta) * (q1 - q_int - ce * (p1 - pt) - ar1 * omega)
    dp2 = beta / (c[V20] - ar2 * theta) * (-q2 + q_int - ce * (p2 - pt) + ar2 * omega)
    if (p1 >= ps and dp1 > 0.0) or (p1 <= pt and dp1 < 0.0):
        dp1 = 0.0
    if (p2 >= ps and dp2 > 0.0) or (p2 <= pt and dp2 < 0.0):
        dp2 = 0.0
    torque = load_torque(c, theta, omega, t)
    domega = (p1 * ar1 - p2 * ar2 - c[BTR2] * omega - torque) * c[INV_J]
    return omega, domega, dp1, dp2


@njit(cache=True)
def rk4(c, x, u, t, h):
    """One RK4 sub-step of the state x = (theta, omega, P_1, P_2, x_v, dx_v), in place."""
    theta, omega, p1, p2, xv, dxv = x[0], x[1], x[2], x[3], x[4], x[5]
    hh = 0.5 * h
    h6 = h / 6.0
    kv = c[KV]
    if c[SERVO] != 0.0:
        wn2, tz = c[WN2], c[TWO_ZETA_WN]
        xv_u = kv * u
        xv_a, dxv_a = xv, dxv
        ddxv_a = wn2 * (xv_u - xv_a) - tz * dxv_a
        xv_b, dxv_b = xv + hh * dxv_a, dxv + hh * ddxv_a
        ddxv_b = wn2 * (xv_u - xv_b) - tz * dxv_b
        xv_c, dxv_c = xv + hh * dxv_b, dxv + hh * ddxv_b
        ddxv_c = wn2 * (xv_u - xv_c) - tz * dxv_c
        xv_d, dxv_d = xv + h * dxv_c, dxv + h * ddxv_c
        ddxv_d = wn2 * (xv_u - xv_d) - tz * dxv_d
        xv += h6 * (dxv_a + 2.0 * (dxv_b + dxv_c) + dxv_d)
        dxv += h6 * (ddxv_a + 2.0 * (ddxv_b + ddxv_c) + ddxv_d)
    else:
        xv_a = xv_b = xv_c = xv_d = kv * u
    dth_a, dom_a, dp1_a, dp2_a = derivatives(c, theta, omega, p1, p2, xv_a, t)
    t_half = t + hh
    dth_b, dom_b, dp1_b, dp2_b = derivatives(c, theta + hh * dth_a, omega + hh * dom_a, p1 + hh * dp1_a,
                                             p2 + hh * dp2_a, xv_b, t_half)
    dth_c, dom_c, dp1_c, dp2_c = derivatives(c, theta + hh * dth_b, omega + hh * dom_b, p1 + hh * dp1_b,
                                             p2 + hh * dp2_b, xv_c, t_half)
    dth_d, dom_d, dp1_d, dp2_d = derivatives(c, theta + h * dth_c, omega + h * dom_c, p1 + h * dp1_c,
                                             p2 + h * dp2_c, xv_d, t + h)
    x[0] = theta + h6 * (dth_a + 2.0 * (dth_b + dth_c) + dth_d)
    x[1] = omega + h6 * (dom_a + 2.0 * (dom_b + dom_c) + dom_d)
    x[2] = _clip_pressure(c, p1 + h6 * (dp1_a + 2.0 * (dp1_b + dp1_c) + dp1_d))
    x[3] = _clip_pressure(c, p2 + h6 * (dp2_a + 2.0 * (dp2_b + dp2_c) + dp2_d))
    x[4] = xv
    x[5] = dxv


@njit(cache=True)
def spool(c, x, u):
    """x_v: K_v u of (8), or the state's under the second-order servo valve."""
    return x[4] if c[SERVO] != 0.0 else c[KV] * u


@njit(cache=True)
def pressure_stiffness(c, x, u):
    """Largest eigenvalue magnitude of the pressure equations' diagonal Jacobian at x."""
    xv = spool(c, x, u)
    k = abs(c[ORIFICE] * xv)
    ps, pt, d2 = c[PS], c[PT], c[D2]
    p1 = _clip_pressure(c, x[2])
    p2 = _clip_pressure(c, x[3])
    if xv >= 0.0:
        dp_a, dp_b = ps - p1, p2 - pt
    else:
        dp_a, dp_b = p1 - pt, ps - p2
    slope_a = (0.5 * dp_a * dp_a + d2) / (dp_a * dp_a + d2) ** 1.25
    slope_b = (0.5 * dp_b * dp_b + d2) / (dp_b * dp_b + d2) ** 1.25
    v1 = max(c[V10] + c[AR1] * x[0], c[V1_MIN])
    v2 = max(c[V20] - c[AR2] * x[0], c[V2_MIN])
    return c[BETA] * max((k * slope_a + c[LEAK]) / v1, (k * slope_b + c[LEAK]) / v2)


@njit(cache=True)
def stiffness_bound(c, x, u, command, duration):
    """An upper bound of ``pressure_stiffness`` over the coming ``duration`` from x."""
    xv = c[KV] * max(abs(command), abs(u))
    if c[SERVO] != 0.0:
        xv = max(2.0 * xv, abs(x[4]) + abs(x[5]) * duration)
    reach = abs(x[1]) * duration + 0.01
    v1 = max(c[V10] + c[AR1] * (x[0] - reach), c[V1_MIN])
    v2 = max(c[V20] - c[AR2] * (x[0] + reach), c[V2_MIN])
    return c[BETA] / min(v1, v2) * (c[ORIFICE] * xv / c[ROOT_DELTA] + c[LEAK])


@njit(cache=True)
def plant_step(c, x, t, u, command, sample_period, substeps, delay):
    """:meth:`NonlinearPlant.step` of x (updated in place) at time t, input u then ``command``
    (already saturated) from ``delay`` s on; returns the new time."""
    T = sample_period
    n = substeps
    check = 0.5 * stiffness_bound(c, x, u, command, T) * T > n
    x0 = x.copy()
    while True:
        h = T / n
        switch = min(max(int(np.rint(delay * n / T)), 0), n)
        x[:] = x0
        tt, uu, lam = t, u, 0.0
        for i in range(n):
            if i == switch:
                uu = command
            if check:
                lam = max(lam, pressure_stiffness(c, x, uu))
            rk4(c, x, uu, tt, h)
            tt += h
        needed = int(math.ceil(0.5 * lam * T))
        if needed <= n:
            break
        n = max(needed, 2 * n)
    return T * np.rint(tt / T)
