"""Control laws (14)-(25) and the PID baseline behind one interface."""
from __future__ import annotations

import dataclasses
import math
import random

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from circhyd_ros.core.control.afsmc import Afsmc, AfsmcParameters
from circhyd_ros.core.control.asmc import Asmc, AsmcParameters
from circhyd_ros.core.control.base import saturation
from circhyd_ros.core.control.pid import Pid, PidParameters
from circhyd_ros.core.control.registry import LAWS, make_controller
from circhyd_ros.core.control.sliding_mode import SlidingModeController
from circhyd_ros.core.control.smc import Smc, SmcParameters
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.fuzzy import normalized_gain
from circhyd_ros.core.reference import ReferenceSample

T = 1.0e-3
LIMIT = 7.5
#: The laws whose phi_hat adapts (19)/(21).
ADAPTIVE_LAWS = [law for law, cls in LAWS.items() if getattr(cls, "adaptive", False)]

SLIDING = dict(c1=3600.0, c2=120.0, switching_gain=5.0e-3, boundary_layer=0.5,
               phi_1_initial=1.1e-6, phi_2_initial=0.37, phi_3_initial=4.8e-4)
# (19), (21) as printed: the robust-adaptive remedies off (test_robust_adaptation.py tests them).
ADAPTIVE = dict(integral_gain=0.0, adaptation_filter_hz=0.0, e_modification=0.0, gamma_1=1.0e-12, gamma_2=1.0e-7, gamma_3=1.0e-10,
                phi_1_min=1.1e-7, phi_1_max=1.1e-5, phi_2_min=0.037, phi_2_max=3.7,
                phi_3_min=4.8e-5, phi_3_max=4.8e-3, adaptation_dead_zone=0.0)
FUZZY = dict(sliding_surface_scale=50.0, sliding_rate_scale=5000.0, gain_min=1.0e-4, gain_max=4.0e-4,
             sliding_rate_time_constant=2.0e-3)


def smc_params(**kw):
    return SmcParameters(**{**SLIDING, "proportional_gain": 2.0e-4, **kw}).validated()


def asmc_params(**kw):
    return AsmcParameters(**{**SLIDING, **ADAPTIVE, "proportional_gain": 2.0e-4, **kw}).validated()


def afsmc_params(**kw):
    return AfsmcParameters(**{**SLIDING, **ADAPTIVE, **FUZZY, **kw}).validated()


def pid_params(**kw):
    return PidParameters(**{"kp": 40.0, "ki": 100.0, "kd": 0.2, "derivative_time_constant": 2.0e-3,
                            "output_limit": 10.0, **kw}).validated()


PARAMS = {"smc": smc_params, "asmc": asmc_params, "afsmc": afsmc_params, "pid": pid_params}


def controller(law, **kw):
    """The law with the gains above, or with its own defaults (a law added since)."""
    params = PARAMS[law](**kw) if law in PARAMS else LAWS[law].parameter_class().updated(kw)
    return make_controller(law, params, T, LIMIT)


def est(x1=0.0, x2=0.0, x3=0.0):
    return StateEstimate(x1, x2, x3)


def ref(a=0.0, v=0.0, acc=0.0, j=0.0):
    return ReferenceSample(a, v, acc, j)


def outputs(c, steps):
    return [dataclasses.astuple(c.update(e, r)) for e, r in steps]


def random_steps(seed, n=40, scale=1.0):
    rng = random.Random(seed)
    g = lambda s: rng.uniform(-s, s)  # noqa: E731
    return [(est(g(scale), g(5 * scale), g(50 * scale)), ref(g(scale), g(5 * scale), g(50 * scale), g(500 * scale)))
            for _ in range(n)]


FINITE = st.floats(-1.0e6, 1.0e6, allow_nan=False, allow_infinity=False)
STEP = st.tuples(st.tuples(FINITE, FINITE, FINITE), st.tuples(FINITE, FINITE, FINITE, FINITE))


# --- any input ---------------------------------------------------------------------------
@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.sampled_from(sorted(LAWS)), st.lists(STEP, min_size=1, max_size=8))
def test_output_is_finite_and_within_the_valve_limits(law, steps):
    c = controller(law)
    for e, r in steps:
        out = c.update(est(*e), ref(*r))
        values = [v for v in dataclasses.astuple(out) if not isinstance(v, tuple)] + list(out.phi_hat)
        assert all(math.isfinite(v) for v in values)
        assert -LIMIT <= out.command <= LIMIT
        assert out.command == min(max(out.unsaturated, -LIMIT), LIMIT)


@settings(max_examples=100, deadline=None, derandomize=True)
@given(st.sampled_from(ADAPTIVE_LAWS), st.lists(STEP, min_size=1, max_size=12), st.integers(0, 2 ** 16))
def test_phi_hat_never_leaves_its_projection_bounds(law, steps, seed):
    """Fast adaptation and narrow bounds, so that the projection (21) is what keeps phi_hat in."""
    bounds = dict(phi_1_min=1.0e-6, phi_1_max=1.2e-6, phi_2_min=0.3, phi_2_max=0.4,
                  phi_3_min=4.0e-4, phi_3_max=6.0e-4, phi_1_initial=1.1e-6, phi_2_initial=0.37,
                  phi_3_initial=5.0e-4, gamma_1=1.0e-3, gamma_2=1.0, gamma_3=1.0)
    c = controller(law, **bounds)
    lo = [bounds[f"phi_{i}_min"] for i in (1, 2, 3)]
    hi = [bounds[f"phi_{i}_max"] for i in (1, 2, 3)]
    for e, r in steps + random_steps(seed, 20):
        e = e if isinstance(e, StateEstimate) else est(*e)
        r = r if isinstance(r, ReferenceSample) else ref(*r)
        out = c.update(e, r)
        for i in range(3):
            assert lo[i] <= c.phi_hat[i] <= hi[i]
            assert lo[i] <= out.phi_hat[i] <= hi[i]


def test_projection_21_stops_at_a_bound_and_leaves_it_inwards():
    c = controller("asmc", phi_2_min=0.3, phi_2_max=0.37, gamma_2=1.0e-2)
    # s > 0 and x2 > 0: psi_2 = s x2 > 0 pushes phi_2 up, but it starts at its maximum.
    e, r = est(0.0, 0.5, 0.0), ref(0.01, 0.5, 0.0, 0.0)           # s = c1 * 0.01 = 36
    c.update(e, r)
    assert c.phi_hat[1] == 0.37
    # x2 < 0: psi_2 < 0 moves it down by T gamma_2 psi_2 exactly.
    e = est(0.0, -0.5, 0.0)
    out = c.update(e, ref(0.01, -0.5, 0.0, 0.0))
    assert c.phi_hat[1] == pytest.approx(0.37 + T * 1.0e-2 * out.sliding_surface * (-0.5), rel=1e-12)
    # A step that would overshoot the lower bound lands on it.
    c = controller("asmc", phi_2_min=0.36, phi_2_max=0.38, gamma_2=1.0)
    c.update(est(0.0, -0.5, 0.0), ref(0.01, -0.5, 0.0, 0.0))
    assert c.phi_hat[1] == 0.36


# --- the equations -----------------------------------------------------------------------
E, R = est(0.01, 0.2, -1.5), ref(0.02, 0.1, 0.5, -3.0)


def by_hand(p, e=E, r=R, k=None):
    e1, e2, e3 = r.angle - e.angle, r.velocity - e.velocity, r.acceleration - e.acceleration
    s = p.c1 * e1 + p.c2 * e2 + e3
    regressor = p.c1 * e2 + p.c2 * e3 + r.jerk
    sat = max(-1.0, min(1.0, s / p.boundary_layer)) if p.boundary_layer > 0 else math.copysign(1.0, s)
    k = getattr(p, "proportional_gain", 0.0) if k is None else k
    u = (p.phi_1_initial * regressor + p.phi_2_initial * e.velocity + p.phi_3_initial * e.acceleration
         + k * s + p.switching_gain * sat)
    return s, regressor, u


@pytest.mark.parametrize("sigma", [0.5, 1.0e3, 0.0])
def test_smc_is_equation_16_with_the_third_derivative(sigma):
    p = smc_params(boundary_layer=sigma)
    out = make_controller("smc", p, T, LIMIT).update(E, R)
    s, regressor, u = by_hand(p)
    assert out.sliding_surface == pytest.approx(s, rel=1e-12)
    assert out.error == pytest.approx(R.angle - E.angle)
    assert out.unsaturated == pytest.approx(u, rel=1e-12)
    assert out.equivalent + out.approaching == pytest.approx(out.unsaturated, rel=1e-12)
    # the jerk of theta_d, not its acceleration, multiplies phi_1
    alt = make_controller("smc", p, T, LIMIT).update(E, ref(R.angle, R.velocity, R.acceleration, R.jerk + 1.0))
    assert alt.unsaturated - out.unsaturated == pytest.approx(p.phi_1_initial, rel=1e-9)


def test_asmc_adapts_by_equation_19():
    p = asmc_params(gamma_1=1.0e-12, gamma_2=1.0e-6, gamma_3=1.0e-8)
    c = make_controller("asmc", p, T, LIMIT)
    out = c.update(E, R)
    s, regressor, u = by_hand(p)
    assert out.unsaturated == pytest.approx(u, rel=1e-12)
    assert out.phi_hat == (p.phi_1_initial, p.phi_2_initial, p.phi_3_initial)     # used, then adapted
    expected = [p.phi_1_initial + T * p.gamma_1 * s * regressor,
                p.phi_2_initial + T * p.gamma_2 * s * E.velocity,
                p.phi_3_initial + T * p.gamma_3 * s * E.acceleration]
    assert c.phi_hat == pytest.approx(expected, rel=1e-12)
    assert c.phi_hat != [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]


def test_adaptation_dead_zone():
    """With delta > 0 the law adapts on s - delta sat(s/delta): nothing inside |s| <= delta."""
    p0 = asmc_params(gamma_2=1.0e-3)
    s = by_hand(p0)[0]
    inside = make_controller("asmc", asmc_params(gamma_2=1.0e-3, adaptation_dead_zone=2 * abs(s)), T, LIMIT)
    inside.update(E, R)
    assert inside.phi_hat == [p0.phi_1_initial, p0.phi_2_initial, p0.phi_3_initial]
    outside = make_controller("asmc", asmc_params(gamma_2=1.0e-3, adaptation_dead_zone=0.5 * abs(s)), T, LIMIT)
    outside.update(E, R)
    assert outside.phi_hat[1] == pytest.approx(p0.phi_2_initial + T * 1.0e-3 * 0.5 * s * E.velocity, rel=1e-12)


def test_afsmc_gain_is_the_fuzzy_gain_of_22():
    p = afsmc_params()
    c = make_controller("afsmc", p, T, LIMIT)
    out = c.update(E, R)
    s = by_hand(p)[0]
    k = p.gain_min + (p.gain_max - p.gain_min) * normalized_gain(s / p.sliding_surface_scale, 0.0)
    assert out.sliding_surface_rate == 0.0                                  # no history yet
    assert out.proportional_gain == pytest.approx(k, rel=1e-12)
    assert out.unsaturated == pytest.approx(by_hand(p, k=k)[2], rel=1e-12)
    # second step: ds/dt from the backward difference through the low-pass
    e2 = est(0.011, 0.25, -1.0)
    out2 = c.update(e2, R)
    tau = p.sliding_rate_time_constant
    rate = T / (tau + T) * (out2.sliding_surface - out.sliding_surface) / T
    assert out2.sliding_surface_rate == pytest.approx(rate, rel=1e-12)
    assert out2.proportional_gain == pytest.approx(
        p.gain_min + (p.gain_max - p.gain_min) * normalized_gain(out2.sliding_surface / p.sliding_surface_scale,
                                                                 rate / p.sliding_rate_scale), rel=1e-12)
    assert p.gain_min <= out2.proportional_gain <= p.gain_max


@pytest.mark.parametrize("law", sorted(LAWS))
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_positive_error_gives_positive_command(law, sign):
    c = controller(law)
    out = c.update(est(0.0, 0.0, 0.0), ref(sign * 0.01))
    assert math.copysign(1.0, out.command) == sign and out.command != 0.0
    assert out.error == pytest.approx(sign * 0.01)


# --- state: reset, set_params ------------------------------------------------------------
@pytest.mark.parametrize("law", sorted(LAWS))
def test_reset_restores_the_initial_state(law):
    c, fresh = controller(law), controller(law)
    outputs(c, random_steps(1))
    if law in ADAPTIVE_LAWS:
        assert c.phi_hat != fresh.phi_hat
    c.reset()
    if isinstance(c, SlidingModeController):
        p = c.params
        assert c.phi_hat == [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
    steps = random_steps(2)
    assert outputs(c, steps) == outputs(fresh, steps)


@pytest.mark.parametrize("law", ADAPTIVE_LAWS)
def test_set_params_keeps_the_estimates_and_clips_them_into_new_bounds(law):
    c = controller(law, gamma_2=1.0e-2)
    outputs(c, random_steps(3))
    before = list(c.phi_hat)
    c.set_params(PARAMS[law](gamma_2=1.0e-2, c1=5000.0))
    assert c.phi_hat == before and c.params.c1 == 5000.0
    hi = 0.5 * (before[1] + PARAMS[law]().phi_2_min)
    c.set_params(PARAMS[law](gamma_2=1.0e-2, phi_2_max=hi, phi_2_initial=min(0.37, hi)))
    assert c.phi_hat[0] == before[0] and c.phi_hat[1] == min(before[1], hi)


def test_set_params_keeps_the_sliding_rate_history():
    c = controller("afsmc")
    first = c.update(E, R)
    c.set_params(afsmc_params(c2=120.0, sliding_rate_time_constant=0.0))
    second = c.update(est(0.011, 0.25, -1.0), R)
    assert second.sliding_surface_rate == pytest.approx((second.sliding_surface - first.sliding_surface) / T)


def test_smc_has_fixed_phi():
    c = controller("smc")
    p = c.params
    fixed = [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
    for e, r in random_steps(4):
        out = c.update(e, r)
        assert list(out.phi_hat) == fixed and c.phi_hat == fixed
    c.set_params(smc_params(phi_3_initial=9.6e-3))
    assert c.phi_hat[2] == 9.6e-3


def test_set_params_rejects_the_wrong_parameter_class():
    with pytest.raises(TypeError, match="asmc takes AsmcParameters, not SmcParameters"):
        controller("asmc").set_params(smc_params())


# --- PID ---------------------------------------------------------------------------------
def test_pid_integrates_and_its_integrator_stops_while_clamped():
    c = make_controller("pid", pid_params(kp=1.0, ki=100.0, kd=0.0, output_limit=1.0), T, LIMIT)
    # small error: u = kp e + ki sum(e) T
    outs = [c.update(est(), ref(0.1)) for _ in range(5)]
    for k, out in enumerate(outs, start=1):
        assert out.unsaturated == pytest.approx(0.1 + 100.0 * 0.1 * T * k, rel=1e-12)
    # large error: clamped, the integral does not grow (conditional integration)
    big = [c.update(est(), ref(2.0)) for _ in range(200)]
    integral = outs[-1].unsaturated - 0.1
    for out in big:
        assert out.command == 1.0
        assert out.unsaturated == pytest.approx(2.0 + integral, rel=1e-12)
    # so a reversed error leaves the clamp at once (no wind-up to unwind)
    out = c.update(est(), ref(-0.5))
    assert out.command == pytest.approx(-0.5 + integral - 100.0 * 0.5 * T, rel=1e-12)
    assert -1.0 < out.command < 0.0


def test_pid_integrates_back_out_of_the_clamp():
    """The integrator may fill up to the clamp but not beyond, and integrates away from it."""
    c = make_controller("pid", pid_params(kp=0.0, ki=1000.0, kd=0.0, output_limit=1.0), T, LIMIT)
    for _ in range(2000):
        out = c.update(est(), ref(1.0))            # ki e T = 1 per sample
    assert out.command == 1.0 and out.unsaturated == pytest.approx(1.0, rel=1e-12)
    out = c.update(est(), ref(-1.0))
    assert out.unsaturated == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("tau", [2.0e-3, 0.0])
def test_pid_derivative_is_a_first_order_filtered_difference(tau):
    """kd s / (tau s + 1) discretized backward: d_k = (tau d_(k-1) + kd (e_k - e_(k-1))) / (tau + T);
    a unit error step gives kd/(tau + T), then decays by tau/(tau + T) per sample."""
    kd = 0.01
    c = make_controller("pid", pid_params(kp=0.0, ki=0.0, kd=kd, derivative_time_constant=tau), T, LIMIT)
    assert c.update(est(), ref(0.0)).unsaturated == 0.0
    d = [c.update(est(), ref(1.0)).unsaturated for _ in range(6)]
    assert d[0] == pytest.approx(kd / (tau + T), rel=1e-12)
    for a, b in zip(d, d[1:]):
        assert b == pytest.approx(a * tau / (tau + T), rel=1e-12, abs=1e-15)


def test_pid_output_limit_and_valve_limit():
    c = make_controller("pid", pid_params(kp=1000.0, output_limit=100.0), T, 3.0)
    assert c.update(est(), ref(1.0)).command == 3.0
    c = make_controller("pid", pid_params(kp=1000.0, output_limit=2.0), T, 3.0)
    assert c.update(est(), ref(-1.0)).command == -2.0


# --- construction ------------------------------------------------------------------------
def test_make_controller():
    for law, cls in (("afsmc", Afsmc), ("asmc", Asmc), ("smc", Smc), ("pid", Pid)):
        c = make_controller(law, PARAMS[law](), T, LIMIT)
        assert isinstance(c, cls) and c.law == law and c.valve_limit == LIMIT
    with pytest.raises(ValueError, match="unknown controller law 'lqr'"):
        make_controller("lqr")
    with pytest.raises(ValueError, match="sample_period must be positive"):
        make_controller("pid", pid_params(), 0.0)
    with pytest.raises(ValueError, match="valve_limit must be positive"):
        make_controller("pid", pid_params(), T, -1.0)


def test_saturation_24():
    assert [saturation(x) for x in (-3.0, -1.0, -0.2, 0.0, 0.7, 1.0, 9.0)] == [-1.0, -1.0, -0.2, 0.0, 0.7, 1.0, 1.0]
