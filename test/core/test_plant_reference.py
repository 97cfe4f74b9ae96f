"""NonlinearPlant against a plain re-statement of eqs (1)-(8).

NonlinearPlant evaluates its right-hand side as closures with scalar, unrolled RK4 stages (it
runs in a 1 kHz loop).  The reference below writes the same equations and the same numerical
method out plainly: 6-state lists, RK4 by list comprehension, the same stiffness refinement.
Both must agree to rounding over runs that visit every branch: saturated and sign-changing
commands, end stops, the pressure clamps, refined sub-steps, friction, disturbance, payload and
the servo valve.
"""
from __future__ import annotations

import math
import random

import numpy as np
import pytest

from circhyd_ros.core.params import TimingParameters
from circhyd_ros.core.plant import NonlinearPlant, PlantState


class ReferencePlant:
    """Eqs (1), (5), (7), (8) as in the module docstring of circhyd_ros.core.plant."""

    def __init__(self, p, timing, x0):
        self.p, self.timing, self.x, self.t, self.u = p, timing, list(x0), 0.0, 0.0
        self.most_substeps = 0
        self.unsafe_skips = 0      # samples whose stiffness check was skipped but was needed

    def load_torque(self, theta, omega, t):
        p = self.p
        torque = p.payload_mass_kg * p.gravity * p.payload_lever_arm * math.sin(theta) + p.disturbance_torque
        if p.disturbance_amplitude != 0.0:
            torque += p.disturbance_amplitude * math.sin(2.0 * math.pi * p.disturbance_frequency_hz * t)
        if p.coulomb_friction > 0.0 or p.static_friction > 0.0:
            hump = max(p.static_friction, p.coulomb_friction) - p.coulomb_friction
            torque += ((p.coulomb_friction + hump * math.exp(-(omega / p.stribeck_velocity) ** 2))
                       * math.tanh(omega / p.friction_smoothing_velocity))
        k, b = p.end_stop_stiffness, p.end_stop_damping
        if theta > p.end_stop_max:
            torque += k * (theta - p.end_stop_max) + (b * omega if omega > 0.0 else 0.0)
        elif theta < p.end_stop_min:
            torque += k * (theta - p.end_stop_min) + (b * omega if omega < 0.0 else 0.0)
        return torque

    def spool(self, x, u):
        return x[4] if self.p.servo_valve_dynamics else self.p.valve_gain * u

    def pressure_drops(self, x, u):
        p = self.p
        ps, pt = p.supply_pressure, p.tank_pressure
        p1, p2 = min(max(x[2], pt), ps), min(max(x[3], pt), ps)
        xv = self.spool(x, u)
        drops = (ps - p1, p2 - pt) if xv >= 0.0 else (p1 - pt, ps - p2)
        return p1, p2, xv, drops

    def derivatives(self, x, u, t):
        p = self.p
        ps, pt, d2 = p.supply_pressure, p.tank_pressure, p.orifice_transition_pressure ** 2
        theta, omega = x[0], x[1]
        p1, p2, xv, (dp_a, dp_b) = self.pressure_drops(x, u)
        k = p.discharge_area_gradient * math.sqrt(2.0 / p.oil_density) * xv            # (1)
        q1 = k * dp_a / math.sqrt(math.sqrt(dp_a * dp_a + d2))
        q2 = k * dp_b / math.sqrt(math.sqrt(dp_b * dp_b + d2))
        q_int = p.internal_leakage * (p1 - p2)                                           # (5)
        ar1, ar2 = p.area_1 * p.curvature_radius, p.area_2 * p.curvature_radius
        be, ce = p.bulk_modulus, p.external_leakage
        dp1 = be / (p.volume_1 + ar1 * theta) * (q1 - q_int - ce * (p1 - pt) - ar1 * omega)
        dp2 = be / (p.volume_2 - ar2 * theta) * (-q2 + q_int - ce * (p2 - pt) + ar2 * omega)
        if (p1 >= ps and dp1 > 0.0) or (p1 <= pt and dp1 < 0.0):
            dp1 = 0.0
        if (p2 >= ps and dp2 > 0.0) or (p2 <= pt and dp2 < 0.0):
            dp2 = 0.0
        domega = ((p1 * ar1 - p2 * ar2 - p.viscous_damping * p.curvature_radius ** 2 * omega
                   - self.load_torque(theta, omega, t)) * (1.0 / p.total_inertia))         # (7)
        w2 = (2.0 * math.pi * p.servo_valve_bandwidth_hz) ** 2
        two_zeta_w = 2.0 * p.servo_valve_damping * 2.0 * math.pi * p.servo_valve_bandwidth_hz
        ddxv = w2 * (p.valve_gain * u - x[4]) - two_zeta_w * x[5]
        servo = p.servo_valve_dynamics
        return [omega, domega, dp1, dp2, x[5] if servo else 0.0, ddxv if servo else 0.0]

    def stiffness(self, x, u):
        p = self.p
        d2 = p.orifice_transition_pressure ** 2
        p1, p2, xv, drops = self.pressure_drops(x, u)
        k = abs(p.discharge_area_gradient * math.sqrt(2.0 / p.oil_density) * xv)
        leak = p.internal_leakage + p.external_leakage
        v1 = max(p.volume_1 + p.area_1 * p.curvature_radius * x[0], 1.0e-3 * p.volume_1)
        v2 = max(p.volume_2 - p.area_2 * p.curvature_radius * x[0], 1.0e-3 * p.volume_2)
        slopes = [(0.5 * dp * dp + d2) / (dp * dp + d2) ** 1.25 for dp in drops]
        return p.bulk_modulus * max((k * slopes[0] + leak) / v1, (k * slopes[1] + leak) / v2)

    def stiffness_bound(self, command):
        """At zero drop (orifice slope 1 / sqrt(delta)) and where the rod may be by the sample's end.

        The plant checks the stiffness only where this bound does not rule out an unstable sub-step.
        """
        p, x = self.p, self.x
        xv = p.valve_gain * max(abs(command), abs(self.u))
        if p.servo_valve_dynamics:
            xv = max(2.0 * xv, abs(x[4]) + abs(x[5]) * self.timing.sample_period)
        reach = abs(x[1]) * self.timing.sample_period + 0.01
        v1 = max(p.volume_1 + p.area_1 * p.curvature_radius * (x[0] - reach), 1.0e-3 * p.volume_1)
        v2 = max(p.volume_2 - p.area_2 * p.curvature_radius * (x[0] + reach), 1.0e-3 * p.volume_2)
        orifice = p.discharge_area_gradient * math.sqrt(2.0 / p.oil_density)
        root_delta = math.sqrt(math.sqrt(p.orifice_transition_pressure ** 2))
        leak = p.internal_leakage + p.external_leakage
        return p.bulk_modulus / min(v1, v2) * (orifice * xv / root_delta + leak)

    def rk4(self, x, u, t, h):
        f = self.derivatives
        k1 = f(x, u, t)
        k2 = f([xi + 0.5 * h * ki for xi, ki in zip(x, k1)], u, t + 0.5 * h)
        k3 = f([xi + 0.5 * h * ki for xi, ki in zip(x, k2)], u, t + 0.5 * h)
        k4 = f([xi + h * ki for xi, ki in zip(x, k3)], u, t + h)
        y = [xi + h / 6.0 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4)]
        y[2:4] = [min(max(v, self.p.tank_pressure), self.p.supply_pressure) for v in y[2:4]]
        return y

    def step(self, command, delay=None):
        command = min(max(command, -self.p.valve_limit), self.p.valve_limit)
        T, n = self.timing.sample_period, self.p.substeps
        delay = self.timing.computation_delay if delay is None else delay
        check = 0.5 * self.stiffness_bound(command) * T > n
        while True:
            switch = min(max(int(round(delay * n / T)), 0), n)
            x, t, u, lam, lam_seen = self.x, self.t, self.u, 0.0, 0.0
            for i in range(n):
                u = command if i >= switch else u
                lam_seen = max(lam_seen, self.stiffness(x, u))
                lam = lam_seen if check else 0.0
                x = self.rk4(x, u, t, T / n)
                t += T / n
            if not check and math.ceil(0.5 * lam_seen * T) > n:
                self.unsafe_skips += 1
            if math.ceil(0.5 * lam * T) <= n:
                break
            n = max(math.ceil(0.5 * lam * T), 2 * n)
        self.x, self.t, self.u = x, T * round(t / T), command
        self.most_substeps = max(self.most_substeps, n)
        x = self.x
        return (self.t, x[0], x[1], self.derivatives(x, command, self.t)[1], x[2], x[3],
                self.spool(x, command), self.load_torque(x[0], x[1], self.t), command)


def commands(seed, n):
    """Saturated (also beyond the limit), zero, small, sign-changing and sinusoidal segments."""
    rng = random.Random(seed)
    out = []
    while len(out) < n:
        kind = rng.randrange(4)
        if kind == 0:
            out += [rng.choice([-25.0, -10.0, 0.0, 10.0, 25.0])] * rng.randint(1, 25)
        elif kind == 1:
            out += [rng.uniform(-0.5, 0.5) for _ in range(rng.randint(1, 20))]
        elif kind == 2:
            a = rng.uniform(0.05, 3.0)
            out += [a if k % 4 < 2 else -a for k in range(rng.randint(4, 20))]
        else:
            a, f = rng.uniform(0.1, 10.0), rng.uniform(1.0, 20.0)
            out += [a * math.sin(2.0 * math.pi * f * k * 1e-3) for k in range(rng.randint(10, 60))]
    return out[:n]


NAMES = list(PlantState._fields)
CASES = {
    "table 2 into the upper stop": (dict(), TimingParameters(), 0.9, False, 1),
    "servo valve, friction, disturbance, payload, tank pressure, various delays": (
        dict(servo_valve_dynamics=True, coulomb_friction=1.0, static_friction=2.0, disturbance_torque=1.5,
             disturbance_amplitude=3.0, disturbance_frequency_hz=7.0, payload_mass_kg=10.0,
             tank_pressure=2.0e5), TimingParameters(computation_delay=6.0e-4), -0.9, True, 2),
}


@pytest.mark.parametrize("case", list(CASES))
def test_nonlinear_plant_matches_the_plain_reference(plant_params, case):
    overrides, timing, angle, vary_delay, seed = CASES[case]
    p = plant_params(**overrides)
    plant = NonlinearPlant(p, timing)
    plant.reset(angle=angle)
    s = plant.state()
    x0 = [s.angle, s.velocity, s.pressure_1, s.pressure_2, s.spool_position, 0.0]
    reference = ReferencePlant(p, timing, x0)
    rng = random.Random(7)
    fast, plain = [], []
    for u in commands(seed, 400):
        delay = rng.choice([None, 0.0, 3.3e-4, 1.0e-3]) if vary_delay else None
        fast.append(tuple(plant.step(u, delay)))
        plain.append(reference.step(u, delay))
    fast, plain = np.array(fast), np.array(plain)
    scale = np.max(np.abs(plain), axis=0)            # per quantity: pressures reach P_t = 0
    error = np.max(np.abs(fast - plain) / (np.abs(plain) + scale), axis=0)
    assert np.all(error <= 1e-12), dict(zip(NAMES, error))
    # The runs did visit the branches they are meant to check.
    assert np.any(plain[:, 1] > p.end_stop_max) or np.any(plain[:, 1] < p.end_stop_min)
    assert np.any(plain[:, 4] == p.tank_pressure) or np.any(plain[:, 5] == p.tank_pressure)
    assert np.any(np.abs(plain[:, 8]) == p.valve_limit) and np.any(plain[:, 8] == 0.0)
    assert reference.most_substeps > 2 * p.substeps                    # stiff: refined sub-steps
    # The cheap bound that lets a sample skip the stiffness check never skipped a needed one.
    assert reference.unsafe_skips == 0
