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
from typing import NamedTuple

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


class PlantState(NamedTuple):
    """Physical state at a sample instant (ground truth, never seen by the controller).

    A NamedTuple, not a frozen dataclass: one is built per sample, and a frozen dataclass's
    ``__init__`` sets each field through ``object.__setattr__``."""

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

    def hold(self, command: float) -> None:
        """``command`` (saturated as in (8)) acts from the start of the next sample, until the
        command given to :meth:`step` takes over at its delay."""
        self._u = self._saturated(command)

    def _switch_substep(self, delay: float | None, substeps: int) -> int:
        """Index of the sub-step at which a command ``delay`` s into the sample takes over."""
        if delay is None:
            delay = self._timing.computation_delay
        return min(max(int(round(delay * substeps / self._timing.sample_period)), 0), substeps)


#: The constants of (1)-(8) that :func:`equation_constants` returns, in this order.
EQUATION_CONSTANTS = (
    "orifice", "d2", "ps", "pt", "beta", "ar1", "ar2", "v10", "v20", "ci", "ce", "btr2", "inv_j", "mgl",
    "tau_0", "tau_a", "w_d", "friction", "f_c", "f_s", "v_s", "v_tanh", "stop_min", "stop_max",
    "k_stop", "b_stop", "kv", "servo", "wn2", "two_zeta_wn", "leak", "v1_min", "v2_min", "root_delta",
)


def equation_constants(p: PlantParameters) -> dict[str, float | bool]:
    """The constants of (1)-(8) the plant integrates for ``p``, by name (:data:`EQUATION_CONSTANTS`):
    their one home, read by the closures of the scalar plant and by the compiled kernels."""
    orifice = p.discharge_area_gradient * math.sqrt(2.0 / p.oil_density)   # C_d w sqrt(2/rho) of (1)
    d2 = p.orifice_transition_pressure ** 2                                # regularization delta^2
    ps, pt = p.supply_pressure, p.tank_pressure
    beta = p.bulk_modulus
    ar1, ar2 = p.area_1 * p.curvature_radius, p.area_2 * p.curvature_radius  # A_1 R, A_2 R
    v10, v20 = p.volume_1, p.volume_2
    ci, ce = p.internal_leakage, p.external_leakage
    btr2 = p.viscous_damping * p.curvature_radius ** 2                       # B_t R^2
    inv_j = 1.0 / p.total_inertia
    mgl = p.payload_mass_kg * p.gravity * p.payload_lever_arm
    tau_0, tau_a = p.disturbance_torque, p.disturbance_amplitude
    w_d = 2.0 * math.pi * p.disturbance_frequency_hz
    friction = p.coulomb_friction > 0.0 or p.static_friction > 0.0
    f_c = p.coulomb_friction
    f_s = max(p.static_friction, p.coulomb_friction) - p.coulomb_friction    # Stribeck hump
    v_s, v_tanh = p.stribeck_velocity, p.friction_smoothing_velocity
    stop_min, stop_max = p.end_stop_min, p.end_stop_max
    k_stop, b_stop = p.end_stop_stiffness, p.end_stop_damping
    kv, servo = p.valve_gain, p.servo_valve_dynamics
    wn2 = (2.0 * math.pi * p.servo_valve_bandwidth_hz) ** 2
    two_zeta_wn = 2.0 * p.servo_valve_damping * 2.0 * math.pi * p.servo_valve_bandwidth_hz
    # for the stiffness estimates
    leak = ci + ce
    v1_min, v2_min = 1.0e-3 * v10, 1.0e-3 * v20
    root_delta = math.sqrt(math.sqrt(d2))          # the orifice slope is 1 / sqrt(delta) at zero drop
    return dict(zip(EQUATION_CONSTANTS, (
        orifice, d2, ps, pt, beta, ar1, ar2, v10, v20, ci, ce, btr2, inv_j, mgl, tau_0, tau_a, w_d,
        friction, f_c, f_s, v_s, v_tanh, stop_min, stop_max, k_stop, b_stop, kv, servo, wn2, two_zeta_wn,
        leak, v1_min, v2_min, root_delta)))


def _plant_equations(p: PlantParameters) -> tuple:
    """Eqs (1), (5), (7), (8) and the RK4 sub-step, for the parameters ``p``.

    Returns the functions :class:`NonlinearPlant` integrates, as closures over the constants of
    ``p``: the right-hand side runs 20 times and more per sample, and local names cost nothing
    to look up.  The state is the tuple x = (theta, omega, P_1, P_2, x_v, dx_v): angle,
    velocity, chamber pressures, spool position and velocity (the last two used by the
    second-order servo valve only).
    """
    sqrt, sin, exp, tanh = math.sqrt, math.sin, math.exp, math.tanh
    constants = equation_constants(p)
    (orifice, d2, ps, pt, beta, ar1, ar2, v10, v20, ci, ce, btr2, inv_j, mgl, tau_0, tau_a, w_d,
     friction, f_c, f_s, v_s, v_tanh, stop_min, stop_max, k_stop, b_stop, kv, servo, wn2, two_zeta_wn,
     leak, v1_min, v2_min, root_delta) = (
        constants[name] for name in EQUATION_CONSTANTS)

    def load_torque(theta: float, omega: float, t: float) -> float:
        """T_l of (7): payload gravity, disturbance, friction and end-stop contact."""
        torque = mgl * sin(theta) + tau_0
        if tau_a != 0.0:
            torque += tau_a * sin(w_d * t)
        if friction:
            torque += (f_c + f_s * exp(-(omega / v_s) ** 2)) * tanh(omega / v_tanh)
        if theta > stop_max:
            torque += k_stop * (theta - stop_max) + (b_stop * omega if omega > 0.0 else 0.0)
        elif theta < stop_min:
            torque += k_stop * (theta - stop_min) + (b_stop * omega if omega < 0.0 else 0.0)
        return torque

    def spool(x: tuple, u: float) -> float:
        """x_v: K_v u of (8), or the state's under the second-order servo valve."""
        return x[4] if servo else kv * u

    def derivatives(theta: float, omega: float, p1: float, p2: float, xv: float, t: float) -> tuple:
        """d/dt of (theta, omega, P_1, P_2) at spool position xv and time t."""
        # Relief and anti-cavitation valves hold the pressures in [P_t, P_s], also inside the
        # RK4 stages (clamping only after each step let stages see pressures far outside).
        p1 = ps if p1 > ps else (pt if p1 < pt else p1)
        p2 = ps if p2 > ps else (pt if p2 < pt else p2)
        # (1): Q1 into chamber 1, Q2 out of chamber 2; sign(dp) sqrt(|dp|) regularized.
        k = orifice * xv
        if xv >= 0.0:
            dp_a, dp_b = ps - p1, p2 - pt
        else:
            dp_a, dp_b = p1 - pt, ps - p2
        q1 = k * dp_a / sqrt(sqrt(dp_a * dp_a + d2))
        q2 = k * dp_b / sqrt(sqrt(dp_b * dp_b + d2))
        # (5), chamber volumes V_10 + A_1 R theta and V_20 - A_2 R theta
        q_int = ci * (p1 - p2)
        dp1 = beta / (v10 + ar1 * theta) * (q1 - q_int - ce * (p1 - pt) - ar1 * omega)
        dp2 = beta / (v20 - ar2 * theta) * (-q2 + q_int - ce * (p2 - pt) + ar2 * omega)
        if (p1 >= ps and dp1 > 0.0) or (p1 <= pt and dp1 < 0.0):
            dp1 = 0.0
        if (p2 >= ps and dp2 > 0.0) or (p2 <= pt and dp2 < 0.0):
            dp2 = 0.0
        # (7)
        torque = load_torque(theta, omega, t)
        domega = (p1 * ar1 - p2 * ar2 - btr2 * omega - torque) * inv_j
        return omega, domega, dp1, dp2

    def rk4(x: tuple, u: float, t: float, h: float) -> tuple:
        """One classical RK4 step of length h from x at t, input held at u; pressures clamped after.

        Stages a, b, c, d; d<name>_<stage> is the derivative of <name> at that stage.  The spool
        depends on no other state: under (8) it sits at K_v u in every stage, and the servo
        valve's own RK4 stages give it the same stage values as one RK4 of all six states.
        """
        theta, omega, p1, p2, xv, dxv = x
        hh = 0.5 * h
        h6 = h / 6.0
        if servo:  # second-order servo valve: x_v'' = w^2 (K_v u - x_v) - 2 zeta w x_v'
            xv_u = kv * u
            xv_a, dxv_a = xv, dxv
            ddxv_a = wn2 * (xv_u - xv_a) - two_zeta_wn * dxv_a
            xv_b, dxv_b = xv + hh * dxv_a, dxv + hh * ddxv_a
            ddxv_b = wn2 * (xv_u - xv_b) - two_zeta_wn * dxv_b
            xv_c, dxv_c = xv + hh * dxv_b, dxv + hh * ddxv_b
            ddxv_c = wn2 * (xv_u - xv_c) - two_zeta_wn * dxv_c
            xv_d, dxv_d = xv + h * dxv_c, dxv + h * ddxv_c
            ddxv_d = wn2 * (xv_u - xv_d) - two_zeta_wn * dxv_d
            xv += h6 * (dxv_a + 2.0 * (dxv_b + dxv_c) + dxv_d)
            dxv += h6 * (ddxv_a + 2.0 * (ddxv_b + ddxv_c) + ddxv_d)
        else:      # (8)
            xv_a = xv_b = xv_c = xv_d = kv * u
        f = derivatives
        dth_a, dom_a, dp1_a, dp2_a = f(theta, omega, p1, p2, xv_a, t)
        t_half = t + hh
        dth_b, dom_b, dp1_b, dp2_b = f(theta + hh * dth_a, omega + hh * dom_a, p1 + hh * dp1_a,
                                       p2 + hh * dp2_a, xv_b, t_half)
        dth_c, dom_c, dp1_c, dp2_c = f(theta + hh * dth_b, omega + hh * dom_b, p1 + hh * dp1_b,
                                       p2 + hh * dp2_b, xv_c, t_half)
        dth_d, dom_d, dp1_d, dp2_d = f(theta + h * dth_c, omega + h * dom_c, p1 + h * dp1_c,
                                       p2 + h * dp2_c, xv_d, t + h)
        theta += h6 * (dth_a + 2.0 * (dth_b + dth_c) + dth_d)
        omega += h6 * (dom_a + 2.0 * (dom_b + dom_c) + dom_d)
        p1 += h6 * (dp1_a + 2.0 * (dp1_b + dp1_c) + dp1_d)
        p2 += h6 * (dp2_a + 2.0 * (dp2_b + dp2_c) + dp2_d)
        return (theta, omega, ps if p1 > ps else (pt if p1 < pt else p1),
                ps if p2 > ps else (pt if p2 < pt else p2), xv, dxv)

    def pressure_stiffness(x: tuple, u: float) -> float:
        """Largest eigenvalue magnitude of the pressure equations' own Jacobian (diagonal) at x.

        d(Q_i)/d(P_i) of the regularized orifice law (1) plus leakage, times beta_e / V_i.
        """
        xv = x[4] if servo else kv * u
        k = abs(orifice * xv)
        p1 = ps if x[2] > ps else (pt if x[2] < pt else x[2])
        p2 = ps if x[3] > ps else (pt if x[3] < pt else x[3])
        if xv >= 0.0:
            dp_a, dp_b = ps - p1, p2 - pt
        else:
            dp_a, dp_b = p1 - pt, ps - p2
        # d/d(dp) of dp (dp^2 + delta^2)^(-1/4) = (dp^2/2 + delta^2) / (dp^2 + delta^2)^(5/4)
        slope_a = (0.5 * dp_a * dp_a + d2) / (dp_a * dp_a + d2) ** 1.25
        slope_b = (0.5 * dp_b * dp_b + d2) / (dp_b * dp_b + d2) ** 1.25
        v1 = max(v10 + ar1 * x[0], v1_min)
        v2 = max(v20 - ar2 * x[0], v2_min)
        return beta * max((k * slope_a + leak) / v1, (k * slope_b + leak) / v2)

    def stiffness_bound(x: tuple, u: float, command: float, duration: float) -> float:
        """An upper bound of ``pressure_stiffness`` over the coming ``duration`` from x.

        The orifice slope is largest at zero drop (1 / sqrt(delta)); the volumes are taken where
        the rod may be by the end of the sample.
        """
        xv = kv * max(abs(command), abs(u))
        if servo:  # the second-order spool may overshoot its static position, or be on its way
            xv = max(2.0 * xv, abs(x[4]) + abs(x[5]) * duration)
        reach = abs(x[1]) * duration + 0.01
        v1 = max(v10 + ar1 * (x[0] - reach), v1_min)
        v2 = max(v20 - ar2 * (x[0] + reach), v2_min)
        return beta / min(v1, v2) * (orifice * xv / root_delta + leak)

    return load_torque, spool, derivatives, rk4, pressure_stiffness, stiffness_bound


class NonlinearPlant(SampledPlant):
    """Eqs (1)-(8) integrated sample by sample; see the module docstring.

    The equations themselves are in :func:`_plant_equations`.
    """

    # State tuple: angle, velocity, P1, P2, spool position, spool velocity.
    def __init__(self, params: PlantParameters | None = None, timing: TimingParameters | None = None):
        super().__init__(params, timing)
        self._compile()
        self.reset()

    # -- configuration -------------------------------------------------------------------
    def set_params(self, params: PlantParameters) -> None:
        """Apply new parameters between two samples, keeping the physical state."""
        self._params = params.validated()
        self._compile()

    _EQUATIONS = ("_load_torque", "_spool", "_derivatives", "_rk4", "_pressure_stiffness", "_stiffness_bound")

    def _compile(self) -> None:
        """Bind the functions of :func:`_plant_equations` for the current parameters."""
        self.__dict__.update(zip(self._EQUATIONS, _plant_equations(self._params)))

    def __getstate__(self) -> dict:
        """For pickle and copy: closures do not pickle, they are rebuilt from the parameters."""
        return {k: v for k, v in self.__dict__.items() if k not in self._EQUATIONS}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._compile()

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
        self._x = (theta, 0.0, p1, p2, 0.0, 0.0)
        self._t = 0.0
        self._u = 0.0

    def state(self) -> PlantState:
        """Ground truth at the current instant."""
        x, u, t = self._x, self._u, self._t
        theta, omega, p1, p2 = x[0], x[1], x[2], x[3]
        xv = self._spool(x, u)
        acceleration = self._derivatives(theta, omega, p1, p2, xv, t)[1]
        return PlantState(t, theta, omega, acceleration, p1, p2, xv, self._load_torque(theta, omega, t), u)

    # -- integration ---------------------------------------------------------------------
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
        rk4, stiffness = self._rk4, self._pressure_stiffness
        x0, u0 = self._x, self._u
        check = 0.5 * self._stiffness_bound(x0, u0, command, T) * T > n   # else no sub-step can be unstable
        while True:
            h = T / n
            switch = self._switch_substep(delay, n)
            x, t, u, lam = x0, self._t, u0, 0.0
            for i in range(n):
                if i == switch:
                    u = command
                if check:
                    lam = max(lam, stiffness(x, u))
                x = rk4(x, u, t, h)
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


#: Plant parameters known to a stated relative accuracy (``leakage`` scales C_i and C_e together).
UNCERTAIN_PARAMETERS = ("bulk_modulus", "supply_pressure", "inertia", "viscous_damping", "leakage")


def perturbed_parameters(p: PlantParameters, factors: dict[str, float]) -> PlantParameters:
    """``p`` with each named parameter (:data:`UNCERTAIN_PARAMETERS` or any field) multiplied.

    The valve's orifice C_d w of (1) is a property of the valve, not of the supply: a supply
    pressure scaled by f scales the flow gain K_q0 of (4) by sqrt(f).
    """
    changes: dict[str, float] = {}
    for name, f in factors.items():
        if name == "leakage":
            changes["internal_leakage"] = p.internal_leakage * f
            changes["external_leakage"] = p.external_leakage * f
        else:
            changes[name] = getattr(p, name) * f
            if name == "supply_pressure":
                changes["flow_gain"] = p.flow_gain * math.sqrt(f)
    return p.updated(changes)


def generalized_parameter_ranges(nominal: PlantParameters, relative: float = 0.3,
                                 payload_kg: tuple[float, float] = (0.0, 20.0),
                                 names: tuple[str, ...] = UNCERTAIN_PARAMETERS) -> tuple[tuple[float, float], ...]:
    """[min, max] of phi_1, phi_2, phi_3 of (9) over ``names`` within +-``relative`` and the payload range.

    phi_i of (9) is monotone in each of beta_e, K_q (via P_s), J, B_t, C_i, so its extremes lie
    on the corners of the box: all 2^(n+1) of them are evaluated.
    """
    lows: list[float] = [math.inf] * 3
    highs: list[float] = [-math.inf] * 3
    for corner in range(2 ** (len(names) + 1)):
        factors = {n: (1.0 + relative) if corner >> i & 1 else (1.0 - relative) for i, n in enumerate(names)}
        mass = payload_kg[1] if corner >> len(names) & 1 else payload_kg[0]
        g = generalized_parameters(perturbed_parameters(nominal.updated({"payload_mass_kg": mass}), factors))
        for i, v in enumerate((g.phi_1, g.phi_2, g.phi_3)):
            lows[i], highs[i] = min(lows[i], v), max(highs[i], v)
    return tuple(zip(lows, highs))
