"""The closed loop of :func:`~circhyd_ros.core.closed_loop.simulate` as one Numba kernel.

Sensor (noise drawn up front from the same generator calls), tracking filter or Levant
differentiator, the sliding-mode laws (SMC, ASMC, AFSMC with every option of
:mod:`~circhyd_ros.core.control.sliding_mode`) and PID, and the nonlinear plant of
:mod:`.plant`, sample by sample in the order ``simulate`` runs them.  Gains, filter gains and the
reference are computed by the reference code in Python; the kernel only does the arithmetic.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .plant import derivatives, load_torque, plant_step, spool

#: Columns of the kernel's output, each a name of closed_loop.SERIES.
COLUMNS = ("time", "reference", "reference_velocity", "reference_acceleration", "reference_jerk",
           "angle", "velocity", "acceleration", "measured_angle", "x1", "x2", "x3", "command", "unsaturated",
           "error", "sliding_surface", "sliding_surface_rate", "phi_hat_1", "phi_hat_2", "phi_hat_3",
           "proportional_gain", "equivalent", "approaching", "pressure_1", "pressure_2", "load_torque",
           "spool_position", "applied_command")
(TIME, REF, REF_V, REF_A, REF_J, ANGLE, VELOCITY, ACCEL, MEASURED, X1, X2, X3, COMMAND, UNSATURATED, ERROR, S,
 S_RATE, PHI_1, PHI_2, PHI_3, GAIN, EQUIVALENT, APPROACHING, P1, P2, LOAD, SPOOL, APPLIED) = range(len(COLUMNS))

#: Law codes of the kernel.
LAW_PID, LAW_SLIDING = 0, 1
#: Sliding-mode parameter array layout (:func:`sliding_mode_array` fills it).
SM_FIELDS = ("c1", "c2", "integral_gain", "desired_compensation", "switching_gain", "boundary_layer",
             "phi_1_initial", "phi_2_initial", "phi_3_initial", "proportional_gain", "adaptive", "fuzzy",
             "gamma_1", "gamma_2", "gamma_3", "phi_1_min", "phi_1_max", "phi_2_min", "phi_2_max", "phi_3_min",
             "phi_3_max", "adaptation_dead_zone", "adaptation_filter_hz", "sigma_modification", "e_modification",
             "sliding_surface_scale", "sliding_rate_scale", "gain_min", "gain_max", "sliding_rate_time_constant",
             "composite_gain", "prediction_normalization", "prediction_filter_hz", "prediction_memory",
             "prediction_disturbance_gain")
(C1, C2, C0, DESIRED, ETA, SIGMA, PHI1_0, PHI2_0, PHI3_0, K_S, ADAPTIVE, FUZZY, G1, G2, G3, PHI1_MIN, PHI1_MAX,
 PHI2_MIN, PHI2_MAX, PHI3_MIN, PHI3_MAX, DEAD_ZONE, FILTER_HZ, SIGMA_MOD, E_MOD, S_SCALE, RATE_SCALE, GAIN_MIN,
 GAIN_MAX, RATE_TAU, KAPPA, PRED_NU, PRED_HZ, PRED_MEMORY, PRED_GAMMA_D) = range(len(SM_FIELDS))
PID_FIELDS = ("kp", "ki", "kd", "derivative_time_constant", "output_limit")
#: Status codes of :func:`run_loop`.
OK, NON_FINITE, ABORTED = 0, 1, 2
#: Filter codes.
FILTER_TRACKING, FILTER_LEVANT = 0, 1


@njit(cache=True)
def _saturation(x):
    """sat of (24)."""
    return x if -1.0 <= x <= 1.0 else math.copysign(1.0, x)


@njit(cache=True)
def _active(x):
    """fuzzy._active: left active membership index and the degrees of labels i and i + 1."""
    x = min(max(x, -1.0), 1.0)
    i = min(int((x + 1.0) * 2.0), 3)
    w_right = min(max((x - (-1.0 + 0.5 * i)) * 2.0, 0.0), 1.0)
    return i, 1.0 - w_right, w_right


@njit(cache=True)
def _normalized_gain(rules, s_n, r_n):
    """Centre-average defuzzification (22) over Table 1 (``rules``), product inference."""
    i, a0, a1 = _active(s_n)
    j, b0, b1 = _active(r_n)
    num = a0 * (b0 * rules[i, j] + b1 * rules[i, j + 1]) + a1 * (b0 * rules[i + 1, j] + b1 * rules[i + 1, j + 1])
    return num / ((a0 + a1) * (b0 + b1))


@njit(cache=True)
def run_loop(plant_c, T, substeps, delay, valve_limit, x0, noise, sensor_min, resolution, levels,
             filter_method, filter_gains, levant_h, levant_substeps, reference, law, q, rules, abort_error, out):
    """Fill ``out`` (samples x COLUMNS); returns (status, sample): OK, NON_FINITE (the law's command at
    that sample) or ABORTED (|theta_d - x1| above ``abort_error`` there, before the law ran)."""
    n = out.shape[0]
    x = x0.copy()
    t_plant, u_applied = 0.0, 0.0
    z0, z1, z2 = 0.0, 0.0, 0.0
    started = False
    # sliding-mode state
    ph1, ph2, ph3 = q[PHI1_0], q[PHI2_0], q[PHI3_0]
    s_prev, s_rate, e_int = 0.0, 0.0, 0.0
    have_prev, have_lp = False, False
    y0, y1, y2, y3 = 0.0, 0.0, 0.0, 0.0
    pf = np.zeros(14)   # composite term: 4 low-pass stages each of x1, u, sin(x1); the last x1, sin(x1)
    mem = np.zeros(30)  # its R (5 x 5) and Q
    wv, est, rates = np.zeros(5), np.zeros(5), np.zeros(5)
    d0, d1 = 0.0, 0.0
    have_pf, u_prev = False, 0.0
    # pid state
    integral, derivative, e_prev = 0.0, 0.0, 0.0
    for k in range(n):
        t = k * T
        row = out[k]
        # ground truth at t_k (NonlinearPlant.state)
        theta, omega = x[0], x[1]
        xv = spool(plant_c, x, u_applied)
        accel = derivatives(plant_c, theta, omega, x[2], x[3], xv, t_plant)[1]
        # sensor (AngleSensor.read)
        code = math.floor((theta + noise[k] - sensor_min) / resolution)
        code = min(max(code, 0), levels)
        y = sensor_min + (code + 0.5) * resolution
        # filter (TrackingFilter / LevantDifferentiator .update)
        if not started:
            z0, z1, z2 = y, 0.0, 0.0
            started = True
        elif filter_method == FILTER_TRACKING:
            a = z0 + T * z1 + 0.5 * T * T * z2
            v = z1 + T * z2
            r = y - a
            z0, z1, z2 = a + filter_gains[0] * r, v + filter_gains[1] * r, z2 + filter_gains[2] * r
        else:
            g0, g1, g2 = filter_gains[0], filter_gains[1], filter_gains[2]
            for _ in range(levant_substeps):
                e0 = z0 - y
                v0 = -g0 * abs(e0) ** (2.0 / 3.0) * math.copysign(1.0, e0) + z1
                e1 = z1 - v0
                v1 = -g1 * math.sqrt(abs(e1)) * math.copysign(1.0, e1) + z2
                e2 = z2 - v1
                v2 = -g2 * math.copysign(1.0, e2) if e2 != 0.0 else 0.0
                z0, z1, z2 = z0 + levant_h * v0, z1 + levant_h * v1, z2 + levant_h * v2
        x1, x2, x3 = z0, z1, z2
        rd, rv, ra, rj = reference[k, 0], reference[k, 1], reference[k, 2], reference[k, 3]
        if not abs(rd - x1) <= abort_error:     # NaN trips too (report.comparison's watchdog)
            return ABORTED, k
        # law
        if law == LAW_PID:
            e1 = rd - x1
            if have_prev:
                tau = q[3]
                derivative = (tau * derivative + q[2] * (e1 - e_prev)) / (tau + T)
            have_prev = True
            e_prev = e1
            limit = min(q[4], valve_limit)
            u_pd = q[0] * e1 + derivative
            candidate = integral + q[1] * e1 * T
            u_try = u_pd + candidate
            if -limit <= u_try <= limit or (u_try > limit and e1 < 0.0) or (u_try < -limit and e1 > 0.0):
                integral = candidate
            u = u_pd + integral
            command = _clamp(u, limit)
            s, s_r, o1, o2, o3, gain, u_eq, u_ap = 0.0, 0.0, 0.0, 0.0, 0.0, q[0], 0.0, 0.0
        else:
            e1 = rd - x1
            e2 = rv - x2
            e3 = ra - x3
            c0 = q[C0]
            s = c0 * e_int + q[C1] * e1 + q[C2] * e2 + e3
            if have_prev:
                tau = q[RATE_TAU]
                s_rate += T / (tau + T) * ((s - s_prev) / T - s_rate)
            have_prev = True
            s_prev = s
            s_r = s_rate
            regressor_1 = c0 * e1 + q[C1] * e2 + q[C2] * e3 + rj
            o1, o2, o3 = ph1, ph2, ph3
            if q[DESIRED] != 0.0:
                psi1, psi2, psi3 = rj, rv, ra
                u_eq = ph1 * regressor_1 + ph2 * psi2 + ph3 * psi3
            else:
                psi1, psi2, psi3 = regressor_1, x2, x3
                u_eq = ph1 * regressor_1 + ph2 * x2 + ph3 * x3
            if q[FUZZY] != 0.0:
                if math.isfinite(s) and math.isfinite(s_r):
                    g = _normalized_gain(rules, s / q[S_SCALE], s_r / q[RATE_SCALE])
                    gain = q[GAIN_MIN] + (q[GAIN_MAX] - q[GAIN_MIN]) * g
                else:
                    gain = math.nan
            else:
                gain = q[K_S]
            sigma = q[SIGMA]
            if sigma > 0.0:
                switching = _saturation(s / sigma)
            else:
                switching = math.copysign(1.0, s) if s != 0.0 else 0.0
            u_ap = gain * s + q[ETA] * switching
            u = u_eq + u_ap
            if c0 > 0.0 and (abs(u) < valve_limit or u * e1 < 0.0):
                e_int += T * e1
            if q[ADAPTIVE] != 0.0:
                delta = q[DEAD_ZONE]
                s_d = s - delta * _saturation(s / delta) if delta > 0.0 else s
                if q[FILTER_HZ] > 0.0:
                    if not have_lp:
                        y0, y1, y2, y3 = s_d, psi1, psi2, psi3
                        have_lp = True
                    else:
                        a = T / (T + 1.0 / (2.0 * math.pi * q[FILTER_HZ]))
                        y0, y1, y2, y3 = y0 + a * (s_d - y0), y1 + a * (psi1 - y1), y2 + a * (psi2 - y2), \
                            y3 + a * (psi3 - y3)
                    sa, r1, r2, r3 = y0, y1, y2, y3
                else:
                    sa, r1, r2, r3 = s_d, psi1, psi2, psi3
                p1, p2, p3 = 0.0, 0.0, 0.0
                if q[KAPPA] > 0.0:     # sliding_mode._prediction_term
                    sin_x1 = math.sin(x1)
                    if not have_pf:
                        for i in range(4):
                            pf[i], pf[4 + i], pf[8 + i] = x1, u_prev, sin_x1
                        pf[12], pf[13] = x1, sin_x1
                        mem[:] = 0.0
                        have_pf = True
                    else:
                        b = math.pi * q[PRED_HZ] * T
                        for first in (0, 4, 8):
                            if first == 0:
                                mean = 0.5 * (x1 + pf[12])
                            elif first == 4:
                                mean = u_prev
                            else:
                                mean = 0.5 * (sin_x1 + pf[13])
                            for i in range(first, first + 4):
                                previous = pf[i]
                                pf[i] = ((1.0 - b) * previous + 2.0 * b * mean) / (1.0 + b)
                                mean = 0.5 * (pf[i] + previous)
                        pf[12], pf[13] = x1, sin_x1
                    lam = 2.0 * math.pi * q[PRED_HZ]
                    wv[0] = lam ** 3 * (pf[0] - 3.0 * pf[1] + 3.0 * pf[2] - pf[3])
                    wv[1] = lam * (pf[2] - pf[3])
                    wv[2] = lam ** 2 * (pf[1] - 2.0 * pf[2] + pf[3])
                    wv[3], wv[4] = 1.0, pf[11]
                    m = 1.0 + q[PRED_NU] * (wv[0] ** 2 + wv[1] ** 2 + wv[2] ** 2)
                    am = T / (T + q[PRED_MEMORY])
                    for i in range(5):
                        for j in range(5):
                            mem[5 * i + j] += am * (wv[i] * wv[j] / m - mem[5 * i + j])
                        mem[25 + i] += am * (wv[i] * pf[7] / m - mem[25 + i])
                    est[0], est[1], est[2], est[3], est[4] = ph1, ph2, ph3, d0, d1
                    for i in range(5):
                        acc = 0.0
                        for j in range(5):
                            acc += mem[5 * i + j] * est[j]
                        rates[i] = q[KAPPA] * (acc - mem[25 + i])
                    if q[PRED_GAMMA_D] > 0.0 and math.isfinite(rates[3]) and math.isfinite(rates[4]):
                        d0 -= T * q[PRED_GAMMA_D] * rates[3]
                        d1 -= T * q[PRED_GAMMA_D] * rates[4]
                    p1, p2, p3 = rates[0], rates[1], rates[2]
                leak = q[SIGMA_MOD] + q[E_MOD] * abs(sa)
                ph1 = _adapt(ph1, q[G1] * sa * r1 - q[G1] * p1 - leak * (ph1 - q[PHI1_0]), q[PHI1_MIN], q[PHI1_MAX], T)
                ph2 = _adapt(ph2, q[G2] * sa * r2 - q[G2] * p2 - leak * (ph2 - q[PHI2_0]), q[PHI2_MIN], q[PHI2_MAX], T)
                ph3 = _adapt(ph3, q[G3] * sa * r3 - q[G3] * p3 - leak * (ph3 - q[PHI3_0]), q[PHI3_MIN], q[PHI3_MAX], T)
            command = _clamp(u, valve_limit)
            u_prev = command
        if math.isnan(command):     # base.clamp keeps NaN and clamps +-inf: control_step's guard
            return NON_FINITE, k
        command = _clamp(command, valve_limit)
        row[TIME], row[REF], row[REF_V], row[REF_A], row[REF_J] = t, rd, rv, ra, rj
        row[ANGLE], row[VELOCITY], row[ACCEL], row[MEASURED] = theta, omega, accel, y
        row[X1], row[X2], row[X3] = x1, x2, x3
        row[COMMAND], row[UNSATURATED], row[ERROR], row[S], row[S_RATE] = command, u, e1, s, s_r
        row[PHI_1], row[PHI_2], row[PHI_3], row[GAIN], row[EQUIVALENT], row[APPROACHING] = o1, o2, o3, gain, u_eq, u_ap
        row[P1], row[P2], row[LOAD] = x[2], x[3], load_torque(plant_c, theta, omega, t_plant)
        row[SPOOL], row[APPLIED] = xv, u_applied
        t_plant = plant_step(plant_c, x, t_plant, u_applied, command, T, substeps, delay)
        u_applied = command
    return OK, n


@njit(cache=True)
def _clamp(u, limit):
    """base.clamp, NaN kept as Python's min/max keep it."""
    if u != u:
        return u
    return limit if u > limit else (-limit if u < -limit else u)


@njit(cache=True)
def _adapt(value, rate, lo, hi, T):
    """One Euler step of (19) under the projection (21); a non-finite rate leaves phi_hat."""
    if not math.isfinite(rate):
        return value
    if (value >= hi and rate > 0.0) or (value <= lo and rate < 0.0):
        return value
    return min(max(value + T * rate, lo), hi)
