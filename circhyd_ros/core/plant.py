"""The valve-controlled circular hydraulic actuator: nonlinear plant (1)-(8) and reduced model (9).

The nonlinear plant integrates, with RK4 sub-steps inside each sample (``substeps`` of them, more
where the pressure equations turn stiff: see :meth:`NonlinearPlant.step`),

* the orifice law (1) of the four-way valve, the square root regularized below
  ``orifice_transition_pressure`` so that its slope stays finite at zero drop;
* the chamber continuity equations (5) with volumes V_10 + A_1 R theta and V_20 - A_2 R theta,
  internal leakage C_i (P_1 - P_2) and external leakage C_e P_i.  Written as mass balances,
  chamber 2 reads Q_2 = C_i (P_1 - P_2) - C_e P_2 + A_2 R dtheta - (V_20 - A_2 R theta)/beta_e dP_2,
  where Q_2 is the flow leaving chamber 2 towards the valve: the paper prints + before the last
  term, which would make chamber 2 gain pressure while its oil leaves;
* the rotational dynamics (7), (P_1 A_1 - P_2 A_2) R = T_l + B_t R^2 dtheta + J ddtheta, with
  J = J_l + m l^2 and T_l = m g l sin(theta) + disturbance + friction + end-stop contact;
* the valve (8), x_v = K_v sat(u), or optionally a second-order servo valve.

Pressures stay in [P_t, P_s] (relief and anti-cavitation check valves).  The input is held
(zero-order hold) and switches from the previous to the new command on a sub-step boundary.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .params import PlantParameters, TimingParameters


@dataclass(frozen=True)
class GeneralizedParameters:
    """phi_1, phi_2, phi_3 of the reduced model (9) and the gain that maps T_l to d_t."""

    phi_1: float
    phi_2: float
    phi_3: float
    torque_to_disturbance: float
    torque_rate_to_disturbance: float

    def disturbance(self, load_torque: float, load_torque_rate: float = 0.0) -> float:
        """d_t of (9) from T_l and dT_l/dt."""
        return self.torque_to_disturbance * load_torque + self.torque_rate_to_disturbance * load_torque_rate


def generalized_parameters(p: PlantParameters) -> GeneralizedParameters:
    """phi_1, phi_2, phi_3 and d_t of (9) from Table 2 (K_q = K_q0, K_c = K_c0, J = J_l + m l^2)."""
    eps = p.area_ratio
    kq, kc, kv = p.flow_gain, p.flow_pressure_coefficient, p.valve_gain
    be, a1, r, bt = p.bulk_modulus, p.area_1, p.curvature_radius, p.viscous_damping
    v1, v2, j = p.volume_1, p.volume_2, p.total_inertia
    vsum = eps ** 2 * v1 + v2
    den = kq * kv * be * a1 * r * vsum
    phi_1 = v1 * v2 * j / den
    phi_2 = (a1 ** 2 * r ** 2 + kc * bt * r ** 2) / (kq * kv * a1 * r)
    phi_3 = (kc * be * j * vsum + v1 * v2 * bt * r ** 2) / den
    return GeneralizedParameters(phi_1, phi_2, phi_3, be * kc * vsum / den, v1 * v2 / den)


@dataclass(frozen=True)
class PlantState:
    """Physical state at a sample instant (ground truth, never seen by the controller)."""

    time: float
    angle: float
    velocity: float
    acceleration: float
    pressure_1: float
    pressure_2: float
    spool_position: float
    load_torque: float
    applied_command: float


class SampledPlant:
    """What both plant models share: parameters, sample clock, input saturation and timing."""

    _x: list
    _t: float

    def __init__(self, params: PlantParameters | None = None, timing: TimingParameters | None = None):
        self._params = (params or PlantParameters()).validated()
        self._timing = (timing or TimingParameters()).validated()

    @property
    def params(self) -> PlantParameters:
        return self._params

    @property
    def timing(self) -> TimingParameters:
        return self._timing

    @property
    def time(self) -> float:
        return self._t

    @property
    def angle(self) -> float:
        return self._x[0]

    def _saturated(self, command: float) -> float:
        """The valve input of (8): finite (else ValueError), clamped to the valve limit."""
        command = float(command)
        if not math.isfinite(command):
            raise ValueError(f"valve command must be finite (got {command!r})")
        limit = self._params.valve_limit
        return min(max(command, -limit), limit)

    def _switch_substep(self, delay: float | None, substeps: int) -> int:
        """Index of the sub-step at which a command ``delay`` s into the sample takes over."""
        if delay is None:
            delay = self._timing.computation_delay
        return min(max(int(round(delay * substeps / self._timing.sample_period)), 0), substeps)


class NonlinearPlant(SampledPlant):
    """Eqs (1)-(8) integrated sample by sample; see the module docstring."""

    # State vector: angle, velocity, P1, P2, spool position, spool velocity.
    def __init__(self, params: PlantParameters | None = None, timing: TimingParameters | None = None):
        super().__init__(params, timing)
        self._compile()
        self.reset()

    # -- configuration -------------------------------------------------------------------
    def set_params(self, params: PlantParameters) -> None:
        """Apply new parameters between two samples, keeping the physical state."""
        self._params = params.validated()
        self._compile()

    def _compile(self) -> None:
        p = self._params
        cdw = p.discharge_area_gradient
        self._c = (
            cdw * math.sqrt(2.0 / p.oil_density),            # orifice coefficient
            p.orifice_transition_pressure ** 2,              # regularization delta^2
            p.supply_pressure, p.tank_pressure,
            p.bulk_modulus, p.area_1 * p.curvature_radius, p.area_2 * p.curvature_radius,
            p.volume_1, p.volume_2,
            p.internal_leakage, p.external_leakage,
            p.viscous_damping * p.curvature_radius ** 2,     # B_t R^2
            1.0 / p.total_inertia,
            p.payload_mass_kg * p.gravity * p.payload_lever_arm,
            p.disturbance_torque, p.disturbance_amplitude, 2.0 * math.pi * p.disturbance_frequency_hz,
            p.coulomb_friction, max(p.static_friction, p.coulomb_friction) - p.coulomb_friction,
            p.stribeck_velocity, p.friction_smoothing_velocity,
            p.end_stop_min, p.end_stop_max, p.end_stop_stiffness, p.end_stop_damping,
            p.valve_gain, p.servo_valve_dynamics,
            (2.0 * math.pi * p.servo_valve_bandwidth_hz) ** 2,
            2.0 * p.servo_valve_damping * 2.0 * math.pi * p.servo_valve_bandwidth_hz,
        )
        self._friction_on = p.coulomb_friction > 0.0 or p.static_friction > 0.0

    # -- state ---------------------------------------------------------------------------
    def reset(self, angle: float | None = None) -> None:
        """At rest at ``angle`` (default: initial_angle), pressures balancing the load torque.

        The pressures sit midway between the two steady states of slow motion under (1) with no
        load (P_2 = eps^2 P_s/(1+eps^3) and P_s/(1+eps^3), P_1 = eps P_2), shifted so that
        (P_1 A_1 - P_2 A_2) R balances the static load.
        """
        p = self._params
        theta = p.initial_angle if angle is None else float(angle)
        eps = p.area_ratio
        ps = p.supply_pressure - p.tank_pressure
        p2 = ps * (1.0 + eps ** 2) / (2.0 * (1.0 + eps ** 3))
        load = self._load_torque(theta, 0.0, 0.0)
        p1 = eps * p2 + load / (p.area_1 * p.curvature_radius)
        p1 = min(max(p1 + p.tank_pressure, p.tank_pressure), p.supply_pressure)
        p2 = p2 + p.tank_pressure
        self._x = [theta, 0.0, p1, p2, 0.0, 0.0]
        self._t = 0.0
        self._u = 0.0

    def state(self) -> PlantState:
        """Ground truth at the current instant."""
        dx = self._derivatives(self._x, self._u, self._t)
        theta, omega = self._x[0], self._x[1]
        return PlantState(self._t, theta, omega, dx[1], self._x[2], self._x[3], self._spool(self._x, self._u),
                          self._load_torque(theta, omega, self._t), self._u)

    # -- physics -------------------------------------------------------------------------
    def _load_torque(self, theta: float, omega: float, t: float) -> float:
        """T_l of (7): payload gravity, disturbance, friction and end-stop contact."""
        c = self._c
        torque = c[13] * math.sin(theta) + c[14]
        if c[15] != 0.0:
            torque += c[15] * math.sin(c[16] * t)
        if self._friction_on:
            torque += (c[17] + c[18] * math.exp(-(omega / c[19]) ** 2)) * math.tanh(omega / c[20])
        if theta > c[22]:
            torque += c[23] * (theta - c[22]) + (c[24] * omega if omega > 0.0 else 0.0)
        elif theta < c[21]:
            torque += c[23] * (theta - c[21]) + (c[24] * omega if omega < 0.0 else 0.0)
        return torque

    def _spool(self, x: list, u: float) -> float:
        c = self._c
        return x[4] if c[26] else c[25] * u

    def _derivatives(self, x: list, u: float, t: float) -> tuple:
        c = self._c
        theta, omega = x[0], x[1]
        ps, pt = c[2], c[3]
        # Relief and anti-cavitation valves hold the pressures in [P_t, P_s], also inside the
        # RK4 stages (clamping only after each step let stages see pressures far outside).
        p1, p2 = x[2], x[3]
        p1 = ps if p1 > ps else (pt if p1 < pt else p1)
        p2 = ps if p2 > ps else (pt if p2 < pt else p2)
        if c[26]:  # second-order servo valve
            xv = x[4]
            dxv, ddxv = x[5], c[27] * (c[25] * u - xv) - c[28] * x[5]
        else:      # (8)
            xv = c[25] * u
            dxv = ddxv = 0.0
        k, d2 = c[0] * xv, c[1]
        # (1): Q1 into chamber 1, Q2 out of chamber 2; sign(dp) sqrt(|dp|) regularized.
        if xv >= 0.0:
            dp_a, dp_b = ps - p1, p2 - pt
        else:
            dp_a, dp_b = p1 - pt, ps - p2
        q1 = k * dp_a / math.sqrt(math.sqrt(dp_a * dp_a + d2))
        q2 = k * dp_b / math.sqrt(math.sqrt(dp_b * dp_b + d2))
        q_int = c[9] * (p1 - p2)
        ar1, ar2 = c[5], c[6]
        dp1 = c[4] / (c[7] + ar1 * theta) * (q1 - q_int - c[10] * (p1 - pt) - ar1 * omega)
        dp2 = c[4] / (c[8] - ar2 * theta) * (-q2 + q_int - c[10] * (p2 - pt) + ar2 * omega)
        if (p1 >= ps and dp1 > 0.0) or (p1 <= pt and dp1 < 0.0):
            dp1 = 0.0
        if (p2 >= ps and dp2 > 0.0) or (p2 <= pt and dp2 < 0.0):
            dp2 = 0.0
        # (7)
        domega = (p1 * ar1 - p2 * ar2 - c[11] * omega - self._load_torque(theta, omega, t)) * c[12]
        return (omega, domega, dp1, dp2, dxv, ddxv)

    def _rk4(self, x: list, u: float, t: float, h: float) -> list:
        f = self._derivatives
        k1 = f(x, u, t)
        hh = 0.5 * h
        k2 = f([x[i] + hh * k1[i] for i in range(6)], u, t + hh)
        k3 = f([x[i] + hh * k2[i] for i in range(6)], u, t + hh)
        k4 = f([x[i] + h * k3[i] for i in range(6)], u, t + h)
        h6 = h / 6.0
        y = [x[i] + h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i]) for i in range(6)]
        pt, ps = self._c[3], self._c[2]
        y[2] = min(max(y[2], pt), ps)
        y[3] = min(max(y[3], pt), ps)
        return y

    def _pressure_stiffness(self, x: list, u: float) -> float:
        """Largest eigenvalue magnitude of the pressure equations' own Jacobian (diagonal) at x.

        d(Q_i)/d(P_i) of the regularized orifice law (1) plus leakage, times beta_e / V_i.
        """
        c = self._c
        ps, pt, d2 = c[2], c[3], c[1]
        xv = x[4] if c[26] else c[25] * u
        k = abs(c[0] * xv)
        p1 = ps if x[2] > ps else (pt if x[2] < pt else x[2])
        p2 = ps if x[3] > ps else (pt if x[3] < pt else x[3])
        if xv >= 0.0:
            dp_a, dp_b = ps - p1, p2 - pt
        else:
            dp_a, dp_b = p1 - pt, ps - p2
        # d/d(dp) of dp (dp^2 + delta^2)^(-1/4) = (dp^2/2 + delta^2) / (dp^2 + delta^2)^(5/4)
        slope_a = (0.5 * dp_a * dp_a + d2) / (dp_a * dp_a + d2) ** 1.25
        slope_b = (0.5 * dp_b * dp_b + d2) / (dp_b * dp_b + d2) ** 1.25
        leak = c[9] + c[10]
        v1 = max(c[7] + c[5] * x[0], 1.0e-3 * c[7])
        v2 = max(c[8] - c[6] * x[0], 1.0e-3 * c[8])
        return c[4] * max((k * slope_a + leak) / v1, (k * slope_b + leak) / v2)

    def _stiffness_bound(self, command: float) -> float:
        """An upper bound of :meth:`_pressure_stiffness` over the coming sample.

        The orifice slope is largest at zero drop (1 / sqrt(delta)); the volumes are taken where
        the rod may be by the end of the sample.
        """
        c, x = self._c, self._x
        xv = c[25] * max(abs(command), abs(self._u))
        if c[26]:  # the second-order spool may overshoot its static position
            xv = max(2.0 * xv, abs(x[4]))
        reach = abs(x[1]) * self._timing.sample_period + 0.01
        v1 = max(c[7] + c[5] * (x[0] - reach), 1.0e-3 * c[7])
        v2 = max(c[8] - c[6] * (x[0] + reach), 1.0e-3 * c[8])
        return c[4] / min(v1, v2) * (c[0] * xv / math.sqrt(math.sqrt(c[1])) + c[9] + c[10])

    def step(self, command: float, delay: float | None = None) -> PlantState:
        """Advance one sample; ``command`` replaces the previous one ``delay`` s into the sample.

        The switch happens on the nearest sub-step boundary.  ``delay`` defaults to the
        configured computation delay.  The command is saturated at the valve limit (8).

        The sample takes ``substeps`` RK4 sub-steps unless the pressure equations are too stiff
        for them: near a small pressure drop the orifice law (1) is steep, and with beta_e over
        a chamber volume it gives eigenvalues far beyond the RK4 stability limit (h lambda < 2.78)
        at large valve openings.  The sample is then recomputed with enough sub-steps that
        h lambda <= 2 at every sub-step it visits (at a saturated valve against an end stop,
        several hundred per ms); otherwise the pressures would oscillate between the clamps.
        """
        command = self._saturated(command)
        T = self._timing.sample_period
        n = self._params.substeps
        check = 0.5 * self._stiffness_bound(command) * T > n   # else no sub-step can be unstable
        while True:
            h = T / n
            switch = self._switch_substep(delay, n)
            x, t, u, lam = self._x, self._t, self._u, 0.0
            for i in range(n):
                if i == switch:
                    u = command
                if check:
                    lam = max(lam, self._pressure_stiffness(x, u))
                x = self._rk4(x, u, t, h)
                t += h
            needed = int(math.ceil(0.5 * lam * T))
            if needed <= n:
                break
            n = max(needed, 2 * n)
        self._u = command
        self._x = x
        self._t = T * round(t / T)
        return self.state()


class ReducedPlant(SampledPlant):
    """The reduced third-order model (9): phi_1 dx3 = -phi_2 x2 - phi_3 x3 + u - d_t.

    Same stepping interface as :class:`NonlinearPlant`; d_t comes from the same load torque
    model (gravity and disturbance, no friction or end stops) unless ``disturbance`` is False.
    """

    def __init__(self, params: PlantParameters | None = None, timing: TimingParameters | None = None,
                 *, phi: GeneralizedParameters | None = None, disturbance: bool = True):
        super().__init__(params, timing)
        self.phi = phi or generalized_parameters(self._params)
        self._disturbance = disturbance
        self._h = self._timing.sample_period / self._params.substeps
        self.reset()

    def reset(self, angle: float | None = None) -> None:
        self._x = [self._params.initial_angle if angle is None else float(angle), 0.0, 0.0]
        self._t = 0.0
        self._u = 0.0

    @property
    def states(self) -> tuple[float, float, float]:
        """x1, x2, x3 of (9)."""
        return tuple(self._x)

    def _load(self, theta: float, omega: float, t: float) -> tuple[float, float]:
        p = self._params
        if not self._disturbance:
            return 0.0, 0.0
        mgl = p.payload_mass_kg * p.gravity * p.payload_lever_arm
        w = 2.0 * math.pi * p.disturbance_frequency_hz
        torque = mgl * math.sin(theta) + p.disturbance_torque + p.disturbance_amplitude * math.sin(w * t)
        rate = mgl * math.cos(theta) * omega + p.disturbance_amplitude * w * math.cos(w * t)
        return torque, rate

    def _derivatives(self, x: list, u: float, t: float) -> tuple:
        ph = self.phi
        d_t = ph.disturbance(*self._load(x[0], x[1], t))
        return (x[1], x[2], (-ph.phi_2 * x[1] - ph.phi_3 * x[2] + u - d_t) / ph.phi_1)

    def step(self, command: float, delay: float | None = None) -> tuple[float, float, float]:
        """Advance one sample, with the same input timing as :meth:`NonlinearPlant.step`."""
        command = self._saturated(command)
        n = self._params.substeps
        switch = self._switch_substep(delay, n)
        f, h, x, t = self._derivatives, self._h, self._x, self._t
        for i in range(n):
            if i == switch:
                self._u = command
            k1 = f(x, self._u, t)
            k2 = f([x[j] + 0.5 * h * k1[j] for j in range(3)], self._u, t + 0.5 * h)
            k3 = f([x[j] + 0.5 * h * k2[j] for j in range(3)], self._u, t + 0.5 * h)
            k4 = f([x[j] + h * k3[j] for j in range(3)], self._u, t + h)
            x = [x[j] + h / 6.0 * (k1[j] + 2.0 * (k2[j] + k3[j]) + k4[j]) for j in range(3)]
            t += h
        self._u = command
        self._x = x
        self._t = self._timing.sample_period * round(t / self._timing.sample_period)
        return tuple(x)
