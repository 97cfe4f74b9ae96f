"""The nonlinear plant (1)-(8), the reduced model (9) and the generalized parameters."""
from __future__ import annotations

import dataclasses
import math
import random

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from circhyd_ros.core.params import TimingParameters
from circhyd_ros.core.plant import NonlinearPlant, ReducedPlant, generalized_parameters

NO_DELAY = TimingParameters(sample_period=1.0e-3, computation_delay=0.0)
LEAK_FREE = {"internal_leakage": 0.0, "external_leakage": 0.0}


def run(plant, commands, **kw):
    return [plant.step(u, **kw) for u in commands]


def state_vector(s):
    return np.array([s.angle, s.velocity, s.pressure_1, s.pressure_2])


# --- generalized parameters (9) ------------------------------------------------------------
def test_generalized_parameters_reproduce_table_3(table2, plant_params):
    """phi_1, phi_2 of Table 3 follow from Table 2 (with R = 63.5 mm); phi_3 does not.

    The expressions under (9), typed in again with K_q = K_q0, K_c = K_c0.  Table 2 implies
    phi_3 = 4.8e-4; Table 3 prints 9.6e-3, twenty times more.
    """
    p = plant_params()
    t = table2
    r, j = p.curvature_radius, p.inertia
    eps = t["area_2"] / t["area_1"]
    kq, kc, kv, be = t["flow_gain"], t["flow_pressure_coefficient"], t["valve_gain"], t["bulk_modulus"]
    v10, v20, a1, bt = t["volume_1"], t["volume_2"], t["area_1"], t["viscous_damping"]
    phi_1 = v10 * v20 * j / (kq * kv * be * a1 * r * (eps ** 2 * v10 + v20))
    phi_2 = (a1 ** 2 * r ** 2 + kc * bt * r ** 2) / (kq * kv * a1 * r)
    phi_3 = ((kc * be * j * (eps ** 2 * v10 + v20) + v10 * v20 * bt * r ** 2)
             / (kq * kv * be * a1 * r * (eps ** 2 * v10 + v20)))
    g = generalized_parameters(p)
    assert (g.phi_1, g.phi_2, g.phi_3) == pytest.approx((phi_1, phi_2, phi_3), rel=1e-12)
    assert g.phi_1 == pytest.approx(1.1e-6, rel=0.05)      # Table 3 initial value
    assert g.phi_2 == pytest.approx(0.37, rel=0.02)        # Table 3 initial value
    assert g.phi_3 == pytest.approx(4.8e-4, rel=0.02)      # what Table 2 implies
    assert 9.6e-3 / g.phi_3 > 15.0                          # ... not Table 3's 9.6e-3


def test_disturbance_gain_of_9(plant_params):
    p = plant_params(payload_mass_kg=10.0)
    g = generalized_parameters(p)
    eps, r = p.area_ratio, p.curvature_radius
    vsum = eps ** 2 * p.volume_1 + p.volume_2
    den = p.flow_gain * p.valve_gain * p.bulk_modulus * p.area_1 * r * vsum
    tl, dtl = 3.0, -7.0
    expected = (p.bulk_modulus * p.flow_pressure_coefficient * tl * vsum + dtl * p.volume_1 * p.volume_2) / den
    assert g.disturbance(tl, dtl) == pytest.approx(expected, rel=1e-12)
    # The payload's m l^2 enters J_l, so phi_1 grows in proportion.
    g0 = generalized_parameters(plant_params())
    assert g.phi_1 / g0.phi_1 == pytest.approx((0.06 + 10.0 * 0.2 ** 2) / 0.06, rel=1e-12)


@pytest.mark.parametrize("rho, area_2, tank", [(850.0, 0.49e-3, 0.0), (900.0, 0.3e-3, 0.0), (850.0, 0.49e-3, 2e5)])
def test_discharge_area_gradient_reproduces_kq0(plant_params, rho, area_2, tank):
    """C_d w put into K_q of (4) at P_l = 0, x_v > 0 gives back K_q0."""
    p = plant_params(oil_density=rho, area_2=area_2, tank_pressure=tank)
    eps, ps, pl = p.area_ratio, p.supply_pressure - p.tank_pressure, 0.0
    kq = p.discharge_area_gradient * math.sqrt(((1 + eps) * ps + 1.0 * ((1 - eps) * ps - 2 * pl))
                                               / (rho * (1 + eps ** 3)))
    assert kq == pytest.approx(p.flow_gain, rel=1e-12)


# --- nonlinear plant at rest ---------------------------------------------------------------
def test_at_rest_stays_at_rest_without_leakage(plant_params):
    plant = NonlinearPlant(plant_params(**LEAK_FREE), NO_DELAY)
    s0 = plant.state()
    states = run(plant, [0.0] * 500)
    assert max(abs(s.angle) for s in states) < 1e-12
    assert max(abs(s.velocity) for s in states) < 1e-10
    assert states[-1].pressure_1 == pytest.approx(s0.pressure_1, rel=1e-12)
    assert states[-1].pressure_2 == pytest.approx(s0.pressure_2, rel=1e-12)
    assert states[-1].time == pytest.approx(0.5)


def test_at_rest_drift_is_bounded_by_the_leakage(plant_params):
    """With the valve closed only leakage moves the piston.

    Chamber 1 (the high pressure side, pushing +) loses C_i (P1 - P2) + C_e P1; the piston can
    sink no faster than that volume over A_1 R, so |theta(t)| <= t (C_i dP + C_e P1) / (A_1 R).
    """
    p = plant_params(internal_leakage=2.0e-14, external_leakage=1.0e-15)
    plant = NonlinearPlant(p, NO_DELAY)
    s0 = plant.state()
    states = run(plant, [0.0] * 1000)
    leak = p.internal_leakage * (s0.pressure_1 - s0.pressure_2) + p.external_leakage * s0.pressure_1
    bound = 1.0 * leak / (p.area_1 * p.curvature_radius)
    for s in states:
        assert abs(s.angle) <= bound * s.time * 1.001
    assert states[-1].angle < 0.0                       # it sinks towards the leaking side
    assert abs(states[-1].angle) > 0.1 * bound          # and leakage is not switched off


@pytest.mark.parametrize("u", [0.5, -0.5, 3.0, -3.0])
def test_command_sign_gives_velocity_sign(plant_params, u):
    plant = NonlinearPlant(plant_params(), NO_DELAY)
    states = run(plant, [u] * 20)
    assert all(math.copysign(1.0, s.velocity) == math.copysign(1.0, u) for s in states)
    assert math.copysign(1.0, states[-1].angle) == math.copysign(1.0, u)


def steady_state(p, u):
    """Steady motion under (1), (5), (7) with no leakage, no load, constant u.

    With dP = 0, (5) gives Q1 = A1 R w and Q2 = A2 R w, so Q2 = eps Q1; with (1) this fixes
    the ratio of the two pressure drops, and (7) gives P1 A1 - P2 A2 = B_t R w.  Writing
    f = B_t R |w| / A1 and w0 = K_q0 K_v |u| / (A1 R):
      u > 0: P2 = eps^2 (Ps - f) / (1 + eps^3), P1 = eps P2 + f,  w = w0 sqrt(1 - f/Ps);
      u < 0: P1 = (eps Ps - f) / (1 + eps^3), P2 = Ps - eps^2 P1, |w| = w0 sqrt(eps - f/Ps).
    The second is faster by about sqrt(eps): the oil leaves the small chamber 1 through the same
    orifice width while the large chamber 2 fills from supply.
    """
    eps, ps = p.area_ratio, p.supply_pressure
    w0 = p.flow_gain * p.valve_gain * abs(u) / (p.area_1 * p.curvature_radius)
    a = p.viscous_damping * p.curvature_radius / (p.area_1 * ps)
    e = 1.0 if u > 0 else eps
    w = (-a * w0 * w0 + math.sqrt(a * a * w0 ** 4 + 4.0 * e * w0 * w0)) / 2.0   # w^2 = w0^2 (e - a w)
    f = p.viscous_damping * p.curvature_radius * w / p.area_1
    if u > 0:
        p2 = eps ** 2 * (ps - f) / (1 + eps ** 3)
        p1 = eps * p2 + f
    else:
        p1 = (eps * ps - f) / (1 + eps ** 3)
        p2 = ps - eps ** 2 * p1
    return math.copysign(w, u), p1, p2


@pytest.mark.parametrize("u", [0.1, -0.1])
def test_steady_velocity_and_pressures_follow_the_orifice_law(plant_params, u):
    p = plant_params(**LEAK_FREE)
    plant = NonlinearPlant(p, NO_DELAY)
    s = run(plant, [u] * 250)[-1]
    w, p1, p2 = steady_state(p, u)
    assert s.velocity == pytest.approx(w, rel=1e-3)
    assert s.pressure_1 == pytest.approx(p1, rel=1e-3)
    assert s.pressure_2 == pytest.approx(p2, rel=1e-3)
    ideal = p.flow_gain * p.valve_gain * u / (p.area_1 * p.curvature_radius)
    if u > 0:   # K_q0 K_v u / (A1 R), less the damping's share of the supply pressure
        assert s.velocity == pytest.approx(ideal, rel=0.01)
    else:       # retraction is about sqrt(eps) faster
        assert s.velocity / ideal == pytest.approx(math.sqrt(p.area_ratio), rel=0.01)


def test_leakage_slows_the_steady_velocity_a_little(plant_params):
    u = 0.1
    p = plant_params(internal_leakage=2.0e-14, external_leakage=1.0e-15)
    s = run(NonlinearPlant(p, NO_DELAY), [u] * 250)[-1]
    w_ideal, p1, p2 = steady_state(p, u)
    # The leaking flows C_i (P1 - P2) + C_e P1 do not move the piston.
    lost = p.internal_leakage * (p1 - p2) + p.external_leakage * p1
    assert s.velocity < w_ideal
    assert s.velocity == pytest.approx(w_ideal - lost / (p.area_1 * p.curvature_radius), rel=0.01)
    assert s.velocity == pytest.approx(p.flow_gain * p.valve_gain * u / (p.area_1 * p.curvature_radius), rel=0.03)


# --- chamber 2 continuity sign -------------------------------------------------------------
def test_moving_the_piston_against_a_closed_valve_compresses_chamber_2(plant_params):
    """Q2 leaves chamber 2, so with the valve shut dP2 = beta_e A2 R dtheta / (V20 - A2 R theta).

    Integrated: P2 - P2(0) = beta_e ln(V20 / (V20 - A2 R theta)), and chamber 1 expands:
    P1 - P1(0) = -beta_e ln((V10 + A1 R theta) / V10).  The sign printed in (5) for chamber 2
    (+ V20/beta_e dP2 with + A2 R dtheta) would give dP2 = -beta_e A2 R dtheta / V20 instead:
    P2 would fall while the piston squeezes chamber 2, and this test would fail.
    """
    p = plant_params(**LEAK_FREE)
    plant = NonlinearPlant(p, NO_DELAY)
    s0 = plant.state()
    plant.set_params(dataclasses.replace(p, disturbance_torque=-20.0))   # pushes the rod towards +
    states = run(plant, [0.0] * 10)
    ar1, ar2 = p.area_1 * p.curvature_radius, p.area_2 * p.curvature_radius
    assert states[0].velocity > 0.0
    for s in states:
        assert s.angle > 0.0
        d2 = p.bulk_modulus * math.log(p.volume_2 / (p.volume_2 - ar2 * s.angle))
        d1 = -p.bulk_modulus * math.log((p.volume_1 + ar1 * s.angle) / p.volume_1)
        assert s.pressure_2 - s0.pressure_2 == pytest.approx(d2, rel=1e-6, abs=1.0)
        assert s.pressure_1 - s0.pressure_1 == pytest.approx(d1, rel=1e-6, abs=1.0)
    assert states[0].pressure_2 > s0.pressure_2 and states[0].pressure_1 < s0.pressure_1


# --- saturated inputs, stiffness, end stops -----------------------------------------------
SATURATED = st.lists(st.tuples(st.sampled_from([-10.0, -3.0, 0.0, 3.0, 10.0, 25.0, -25.0]),
                               st.integers(1, 15)), min_size=2, max_size=6)


@settings(max_examples=6, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(SATURATED, st.floats(-0.95, 0.95))
def test_bang_bang_keeps_pressures_in_range_and_everything_finite(plant_params, segments, angle):
    p = plant_params()
    plant = NonlinearPlant(p, NO_DELAY)
    plant.reset(angle=angle)          # anywhere, so that some runs hit an end stop
    # Overshoot into a stop: kinetic energy at the fastest free speed plus the largest hydraulic
    # torque work, against the contact spring: k d^2 / 2 <= J w^2 / 2 + tau d.
    w_max = p.flow_gain * p.valve_gain * p.valve_limit * math.sqrt(p.area_ratio) / (p.area_1 * p.curvature_radius)
    tau = p.supply_pressure * max(p.area_1, p.area_2) * p.curvature_radius
    k = p.end_stop_stiffness
    overshoot = (tau + math.sqrt(tau ** 2 + k * p.inertia * w_max ** 2)) / k
    for u, n in segments:
        for s in run(plant, [u] * n):
            values = tuple(s)
            assert all(math.isfinite(v) for v in values)
            assert p.tank_pressure <= s.pressure_1 <= p.supply_pressure
            assert p.tank_pressure <= s.pressure_2 <= p.supply_pressure
            assert p.end_stop_min - overshoot <= s.angle <= p.end_stop_max + overshoot
            assert abs(s.velocity) <= w_max
            assert abs(s.applied_command) <= p.valve_limit


def test_integration_is_converged_at_saturated_commands(plant_params):
    """The configured sub-steps and 100 of them give the same run under a saturated bang-bang.

    Near a small pressure drop the orifice law makes the pressure equations stiff (eigenvalues
    beta_e / V * dQ/dP up to ~1e6 1/s at full opening), far beyond RK4 with 0.2 ms sub-steps;
    unless the plant refines its sub-steps there the pressures jump between P_t and P_s and the
    angle drifts by centiradians.  Residual differences come from the clamps and the end-stop
    contact, where the right-hand side has kinks.
    """
    rng = random.Random(2)
    commands = []
    while len(commands) < 150:
        commands += [rng.choice([-10.0, 10.0, 0.0, 3.0, -3.0])] * 15
    coarse = NonlinearPlant(plant_params(substeps=5), NO_DELAY)
    fine = NonlinearPlant(plant_params(substeps=100), NO_DELAY)
    a = np.array([state_vector(s) for s in run(coarse, commands)])
    b = np.array([state_vector(s) for s in run(fine, commands)])
    assert np.max(np.abs(a[:, 0] - b[:, 0])) < 5e-3                                    # rad
    assert np.sqrt(np.mean((a[:, 2:] - b[:, 2:]) ** 2)) < 0.02 * plant_params().supply_pressure


@pytest.mark.parametrize("u", [10.0, -10.0])
def test_end_stops_hold_the_angle_at_the_limit(plant_params, u):
    """At a stall against a stop the loaded chamber sits at P_s and the other at P_t.

    The contact spring then carries P_s A R: theta = stop + P_s A_1 R / k (u > 0), or
    stop - P_s A_2 R / k (u < 0).
    """
    p = plant_params(**LEAK_FREE)
    plant = NonlinearPlant(p, NO_DELAY)
    plant.reset(angle=math.copysign(0.95, u))
    states = run(plant, [u] * 120)
    if u > 0:
        expected = p.end_stop_max + p.supply_pressure * p.area_1 * p.curvature_radius / p.end_stop_stiffness
    else:
        expected = p.end_stop_min - p.supply_pressure * p.area_2 * p.curvature_radius / p.end_stop_stiffness
    penetration = abs(expected - (p.end_stop_max if u > 0 else p.end_stop_min))
    s = states[-1]
    assert s.angle == pytest.approx(expected, abs=0.01 * penetration)
    assert abs(s.velocity) < 1e-3
    loaded, vented = (s.pressure_1, s.pressure_2) if u > 0 else (s.pressure_2, s.pressure_1)
    assert loaded == pytest.approx(p.supply_pressure, rel=1e-3)
    assert vented == pytest.approx(p.tank_pressure, abs=1e3)


def test_second_order_servo_valve(plant_params):
    """x_v'' = w^2 (K_v u - x_v) - 2 zeta w x_v': a step overshoots by exp(-pi zeta / sqrt(1 - zeta^2))
    and settles at K_v u of (8)."""
    zeta, f = 0.5, 50.0
    p = plant_params(servo_valve_dynamics=True, servo_valve_bandwidth_hz=f, servo_valve_damping=zeta)
    plant = NonlinearPlant(p, NO_DELAY)
    xv = np.array([s.spool_position for s in run(plant, [0.2] * 200)])
    target = p.valve_gain * 0.2
    assert xv[0] < 0.5 * target                           # no longer the static gain (8)
    assert xv[-1] == pytest.approx(target, rel=1e-6)
    overshoot = math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert np.max(xv) / target == pytest.approx(1 + overshoot, rel=0.01)
    t_peak = math.pi / (2 * math.pi * f * math.sqrt(1 - zeta ** 2))
    assert (np.argmax(xv) + 1) * 1.0e-3 == pytest.approx(t_peak, abs=1.0e-3)


# --- gravity, saturation, bad commands -----------------------------------------------------
@pytest.mark.parametrize("theta0", [0.5, -0.4])
def test_gravity_of_a_payload_pulls_towards_zero(plant_params, theta0):
    p = plant_params(**LEAK_FREE)
    plant = NonlinearPlant(p, NO_DELAY)
    plant.reset(angle=theta0)                       # balanced without payload
    loaded = dataclasses.replace(p, payload_mass_kg=10.0, payload_lever_arm=0.2)
    plant.set_params(loaded)
    s = plant.state()
    mgl = 10.0 * p.gravity * 0.2
    assert s.acceleration == pytest.approx(-mgl * math.sin(theta0) / (p.inertia + 10.0 * 0.2 ** 2), rel=1e-9)
    s = run(plant, [0.0] * 20)[-1]
    assert abs(s.angle) < abs(theta0)               # sags towards 0 on the hydraulic spring
    # reset() with the payload balances it: at rest stays at rest.
    plant.reset(angle=theta0)
    assert abs(plant.state().acceleration) < 1e-6
    assert run(plant, [0.0] * 20)[-1].angle == pytest.approx(theta0, abs=1e-9)


def test_gravity_in_the_reduced_model(plant_params):
    p = plant_params(payload_mass_kg=10.0)
    plant = ReducedPlant(p, NO_DELAY)
    plant.reset(angle=0.5)
    x = [plant.step(0.0) for _ in range(30)]
    assert x[0][2] < 0.0 and x[-1][0] < 0.5
    quiet = ReducedPlant(p, NO_DELAY, disturbance=False)
    quiet.reset(angle=0.5)
    assert [quiet.step(0.0) for _ in range(30)][-1] == (0.5, 0.0, 0.0)


def test_valve_command_saturates_at_the_limit(plant_params):
    p = plant_params(valve_limit=5.0)
    a, b = NonlinearPlant(p, NO_DELAY), NonlinearPlant(p, NO_DELAY)
    for big, clipped in [(50.0, 5.0), (-80.0, -5.0), (1e9, 5.0)]:
        sa, sb = a.step(big), b.step(clipped)
        assert sa.applied_command == clipped
        assert sa.spool_position == pytest.approx(p.valve_gain * clipped)
        assert np.array_equal(state_vector(sa), state_vector(sb))
    r1, r2 = ReducedPlant(p, NO_DELAY), ReducedPlant(p, NO_DELAY)
    assert r1.step(50.0) == r2.step(5.0)


@pytest.mark.parametrize("cls", [NonlinearPlant, ReducedPlant])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_command_raises(plant_params, cls, bad):
    plant = cls(plant_params(), NO_DELAY)
    plant.step(0.1)
    with pytest.raises(ValueError, match="valve command must be finite"):
        plant.step(bad)
    assert plant.time == pytest.approx(1.0e-3)       # the failed step did not advance
    assert math.isfinite(plant.angle)


# --- command timing ------------------------------------------------------------------------
def _commands(n=12, seed=4):
    rng = random.Random(seed)
    return [rng.uniform(-0.3, 0.3) for _ in range(n)]


@pytest.mark.parametrize("cls", [NonlinearPlant, ReducedPlant])
def test_delay_of_a_whole_sample_holds_the_old_command(plant_params, cls):
    """With delay = T the new command never acts within its sample: the run equals a delay-0 run
    fed the commands one sample later."""
    p = plant_params()
    late, early = cls(p, NO_DELAY), cls(p, NO_DELAY)
    cmds = _commands()
    for k, u in enumerate(cmds):
        a = late.step(u, delay=NO_DELAY.sample_period)
        b = early.step(cmds[k - 1] if k else 0.0, delay=0.0)
        va = state_vector(a) if cls is NonlinearPlant else np.array(a)
        vb = state_vector(b) if cls is NonlinearPlant else np.array(b)
        assert np.array_equal(va, vb), k
    # ... and a delay of 0 is not the same run (the comparison can tell them apart).
    other = cls(p, NO_DELAY)
    c = [other.step(u, delay=0.0) for u in cmds][-1]
    assert not np.array_equal(va, state_vector(c) if cls is NonlinearPlant else np.array(c))


def test_command_switches_on_the_sub_step_given_by_the_delay(plant_params):
    """A 1 ms sample of 5 sub-steps with delay 0.4 ms equals five 0.2 ms samples of one sub-step:
    two with the old command, three with the new one."""
    coarse = NonlinearPlant(plant_params(substeps=5), NO_DELAY)
    fine = NonlinearPlant(plant_params(substeps=1), TimingParameters(sample_period=2.0e-4, computation_delay=0.0))
    old = 0.0
    for u in _commands(8, seed=9):
        a = coarse.step(u, delay=4.0e-4)
        for k in range(5):
            b = fine.step(old if k < 2 else u)
        old = u
        assert state_vector(a) == pytest.approx(state_vector(b), rel=1e-12, abs=1e-15)
    assert coarse.time == pytest.approx(fine.time)


def test_default_delay_is_the_configured_computation_delay(plant_params):
    timing = TimingParameters(sample_period=1.0e-3, computation_delay=6.0e-4)
    a, b = NonlinearPlant(plant_params(), timing), NonlinearPlant(plant_params(), timing)
    for u in _commands(5):
        assert np.array_equal(state_vector(a.step(u)), state_vector(b.step(u, delay=6.0e-4)))


# --- reduced versus nonlinear --------------------------------------------------------------
def test_reduced_versus_nonlinear_on_small_steps(plant_params):
    """Open-loop velocity response to +-0.05 V steps, both models from Table 2 (no leakage).

    Found (1 ms samples, steady values after 0.3 s):

    * reduced model (9): symmetric, steady w = u / phi_2 = 0.1346 rad/s, overshoot 28 % at 6 ms
      (zeta = phi_3 / (2 sqrt(phi_1 phi_2)) = 0.37);
    * nonlinear plant: +0.1410 rad/s (+4.7 %: phi_2 holds the loss K_c0 B_t R / (K_q0 K_v A_1)
      of Table 2's K_c0, which the orifice law at this small opening hardly has) and
      -0.2017 rad/s (+50 %, the sqrt(eps) asymmetry of the orifice law that (9) linearizes away);
    * the nonlinear plant rings much longer: its valve damping K_c of (4) is proportional to x_v
      and at 0.05 V is about 18 times smaller than K_c0 (Table 2's K_c0 corresponds to about
      0.9 V), so its velocity first peaks at about 2.4 times the steady value (the linearization
      with that K_c predicts 1.8; the rest comes from the pressures leaving their mid-way start).
    """
    p = plant_params(**LEAK_FREE)
    g = generalized_parameters(p)

    def peak_ratio(phi_3):
        zeta = phi_3 / (2.0 * math.sqrt(g.phi_1 * g.phi_2))
        return 1.0 + math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))

    eps, ps, cdw, rho = p.area_ratio, p.supply_pressure, p.discharge_area_gradient, p.oil_density
    vsum = eps ** 2 * p.volume_1 + p.volume_2
    den = p.flow_gain * p.valve_gain * p.bulk_modulus * p.area_1 * p.curvature_radius * vsum
    result = {}
    for u in (0.05, -0.05):
        nl, rd = NonlinearPlant(p, NO_DELAY), ReducedPlant(p, NO_DELAY)
        w_nl = np.array([s.velocity for s in run(nl, [u] * 300)])
        w_rd = np.array([x[1] for x in run(rd, [u] * 300)])
        result[u] = (w_nl, w_rd)
        assert w_rd[-1] == pytest.approx(u / g.phi_2, rel=1e-9)
        assert np.max(np.abs(w_rd)) / abs(w_rd[-1]) == pytest.approx(peak_ratio(g.phi_3), rel=0.01)
        expected = steady_state(p, u)[0]
        assert w_nl[-1] == pytest.approx(expected, rel=2e-3)
        assert w_nl[-1] / w_rd[-1] == pytest.approx(expected * g.phi_2 / u, rel=2e-3)
        # K_c of (4) at P_l = 0 for this opening, put into phi_3 of (9).
        xv = p.valve_gain * abs(u)
        kc = cdw * xv / math.sqrt(rho * (1 + eps ** 3) * ((1 + eps) * ps + math.copysign(1, u) * (1 - eps) * ps))
        phi_3_small = (kc * p.bulk_modulus * p.total_inertia * vsum
                       + p.volume_1 * p.volume_2 * p.viscous_damping * p.curvature_radius ** 2) / den
        assert kc < p.flow_pressure_coefficient / 10.0
        assert np.max(np.abs(w_nl[:50])) / abs(w_nl[-1]) > 0.95 * peak_ratio(phi_3_small)
        assert peak_ratio(phi_3_small) > 1.5 > peak_ratio(g.phi_3)
    (nl_up, rd_up), (nl_down, rd_down) = result[0.05], result[-0.05]
    assert np.array_equal(rd_up, -rd_down)                                   # (9) is symmetric
    assert -nl_down[-1] / nl_up[-1] == pytest.approx(
        -steady_state(p, -0.05)[0] / steady_state(p, 0.05)[0], rel=2e-3)    # about sqrt(eps)
    assert -nl_down[-1] / nl_up[-1] == pytest.approx(math.sqrt(p.area_ratio), rel=0.01)


def test_reduced_plant_exposes_its_states_and_resets(plant_params):
    plant = ReducedPlant(plant_params(), NO_DELAY)
    x = plant.step(0.2)
    assert plant.states == x and plant.angle == x[0] and plant.time == pytest.approx(1.0e-3)
    plant.reset(angle=0.3)
    assert plant.states == (0.3, 0.0, 0.0) and plant.time == 0.0


def test_nonlinear_set_params_keeps_the_state(plant_params):
    p = plant_params()
    plant = NonlinearPlant(p, NO_DELAY)
    run(plant, [0.4] * 20)
    before = state_vector(plant.state())
    plant.set_params(dataclasses.replace(p, viscous_damping=900.0))
    after = state_vector(plant.state())
    assert np.array_equal(before, after)
    assert plant.params.viscous_damping == 900.0
