"""Desired trajectories and their analytic derivatives (Assumption 1)."""
from __future__ import annotations

import math
import random

import pytest

from circhyd_ros.core.params import ReferenceParameters
from circhyd_ros.core.reference import (DEG, SMOOTH_STEP_PEAK_SLOPE, FourierSeries, JoinedReference, SmoothStep,
                                        SumOfSines, trajectory_from_params)

KINDS = {
    "sine": ReferenceParameters(kind="sine", amplitude_deg=20.0, frequency_hz=0.25, offset_deg=3.0),
    "step": ReferenceParameters(kind="step", step_from_deg=-5.0, step_to_deg=25.0, step_start=1.0,
                                step_duration=0.8, offset_deg=2.0),
    "gait": ReferenceParameters(kind="gait", gait_period=1.1, gait_scale=1.0, offset_deg=-1.0),
    "sines": ReferenceParameters(kind="sines", sines_amplitudes_deg=(10.0, 5.0, 1.0),
                                 sines_frequencies_hz=(0.2, 0.7, 3.0), sines_phases=(0.0, 1.0, -2.0)),
}
H = 1.0e-4


def derivatives(sample):
    return (sample.angle, sample.velocity, sample.acceleration, sample.jerk)


@pytest.mark.parametrize("kind", KINDS)
def test_analytic_derivatives_match_central_differences(kind):
    """Each derivative against the central difference of the one below it.

    The truncation error is h^2/6 times the next-but-one derivative and the rounding error
    about 1e-16 |f| / h; with h = 1e-4 s both are below 1e-6 of the derivative's scale here.
    """
    p = KINDS[kind]
    traj = trajectory_from_params(p)
    rng = random.Random(1)
    times = [rng.uniform(0.0, 10.0) for _ in range(300)]
    if kind == "step":   # keep clear of the two knots (checked separately)
        times = [t for t in times if min(abs(t - 1.0), abs(t - 1.8)) > 3 * H]
        times += [1.0 + 0.8 * k / 50 for k in range(1, 50)]
    scale = [max(abs(derivatives(traj.sample(t))[n]) for t in times) for n in range(4)]
    assert min(scale) > 0.0
    for t in times:
        lo, hi, mid = derivatives(traj.sample(t - H)), derivatives(traj.sample(t + H)), derivatives(traj.sample(t))
        for n in range(3):
            fd = (hi[n] - lo[n]) / (2 * H)
            assert fd == pytest.approx(mid[n + 1], abs=1e-6 * (1.0 + scale[n + 1])), (kind, t, n + 1)


def test_the_papers_sine():
    """x_d = 20 sin(pi t / 2) degrees of Sec. IV-B, in radians, with its derivatives."""
    traj = trajectory_from_params(ReferenceParameters(kind="sine", amplitude_deg=20.0, frequency_hz=0.25,
                                                      offset_deg=0.0))
    a, w = 20.0 * math.pi / 180.0, math.pi / 2.0
    for t in [0.0, 0.3, 1.0, 2.5, 7.7, 40.0]:
        s = traj.sample(t)
        assert s.angle == pytest.approx(a * math.sin(w * t), abs=1e-15)
        assert s.velocity == pytest.approx(a * w * math.cos(w * t), abs=1e-14)
        assert s.acceleration == pytest.approx(-a * w ** 2 * math.sin(w * t), abs=1e-14)
        assert s.jerk == pytest.approx(-a * w ** 3 * math.cos(w * t), abs=1e-14)
    assert traj.sample(1.0).angle == pytest.approx(20.0 * DEG)


def test_smooth_step_reaches_the_target_and_is_c3_at_both_ends():
    step = SmoothStep(start=0.1, end=0.5, t0=2.0, duration=0.5)
    before, after = step.sample(1.0), step.sample(2.5 + 1e-9)
    assert derivatives(before) == (0.1, 0.0, 0.0, 0.0)
    assert derivatives(after) == (0.5, 0.0, 0.0, 0.0)
    assert derivatives(step.sample(100.0)) == (0.5, 0.0, 0.0, 0.0)
    for eps in (1e-3, 1e-5):
        # s(tau) = 35 tau^4 - ...: velocity ~ tau^3, acceleration ~ tau^2, jerk ~ tau at both ends.
        tau = eps / 0.5
        for t, target in ((2.0 + eps, 0.1), (2.5 - eps, 0.5)):
            s = step.sample(t)
            assert s.angle == pytest.approx(target, abs=0.4 * 35 * tau ** 4 * 1.01 + 1e-14)
            assert abs(s.velocity) <= 0.4 * 140 * tau ** 3 / 0.5 * 1.01
            assert abs(s.acceleration) <= 0.4 * 420 * tau ** 2 / 0.5 ** 2 * 1.01
            assert abs(s.jerk) <= 0.4 * 840 * tau / 0.5 ** 3 * 1.01
    mid = step.sample(2.25)
    assert mid.angle == pytest.approx(0.3)                       # symmetric about its middle
    assert mid.velocity == pytest.approx(0.4 * 35.0 / 16.0 / 0.5)  # s'(1/2) = 35/16
    assert mid.acceleration == pytest.approx(0.0, abs=1e-12)
    angles = [step.sample(2.0 + 0.5 * k / 200).angle for k in range(201)]
    assert all(b >= a for a, b in zip(angles, angles[1:]))      # monotonic rise


@pytest.mark.parametrize("kind", KINDS)
def test_offset_shifts_the_angle_only(kind):
    p = KINDS[kind]
    shifted = trajectory_from_params(p.updated({"offset_deg": p.offset_deg + 7.0}))
    base = trajectory_from_params(p)
    for t in [0.0, 0.5, 1.3, 2.0, 4.4]:
        a, b = base.sample(t), shifted.sample(t)
        assert b.angle - a.angle == pytest.approx(7.0 * DEG, abs=1e-12)
        assert (b.velocity, b.acceleration, b.jerk) == pytest.approx((a.velocity, a.acceleration, a.jerk), abs=1e-12)


def test_gait_is_periodic_and_hip_like():
    p = KINDS["gait"].updated({"offset_deg": 0.0})
    traj = trajectory_from_params(p)
    ts = [p.gait_period * k / 400 for k in range(400)]
    for t in ts[::20]:
        assert derivatives(traj.sample(t + 3 * p.gait_period)) == pytest.approx(derivatives(traj.sample(t)), abs=1e-9)
    angles = [traj.sample(t).angle / DEG for t in ts]
    assert 20.0 < max(angles) < 30.0 and -15.0 < min(angles) < -5.0    # "about -10..+25 deg"


def test_sum_of_sines_is_the_sum():
    traj = trajectory_from_params(KINDS["sines"])
    for t in [0.0, 0.37, 1.9]:
        expected = sum(a * DEG * math.sin(2 * math.pi * f * t + ph)
                       for a, f, ph in zip((10.0, 5.0, 1.0), (0.2, 0.7, 3.0), (0.0, 1.0, -2.0)))
        assert traj.sample(t).angle == pytest.approx(expected, abs=1e-14)


def test_fourier_series_derivatives_by_hand():
    f = FourierSeries(mean=0.1, cosines=[0.2], sines=[0.3], period=2.0)
    w, t = math.pi, 0.4
    s = f.sample(t)
    assert s.angle == pytest.approx(0.1 + 0.2 * math.cos(w * t) + 0.3 * math.sin(w * t))
    assert s.jerk == pytest.approx(w ** 3 * (0.2 * math.sin(w * t) - 0.3 * math.cos(w * t)))


def test_bad_trajectories_are_rejected():
    with pytest.raises(ValueError, match="equal length"):
        SumOfSines([1.0], [1.0, 2.0], [0.0])
    with pytest.raises(ValueError, match="duration must be positive"):
        SmoothStep(0.0, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="unknown trajectory kind"):
        trajectory_from_params(ReferenceParameters(kind="square"))


# -- JoinedReference: the controller joins the joint where it is ----------------------------------
def _joined(duration: float = 0.5, velocity: float = 1.0, threshold_deg: float = 1.0) -> JoinedReference:
    return JoinedReference(trajectory_from_params(KINDS["sine"]), duration, velocity, threshold_deg * DEG)


def test_a_join_starts_at_the_joint_and_ends_on_theta_d_smooth_to_jerk():
    ref = _joined()
    theta_d = ref.trajectory
    t0 = 1.3
    assert ref.join(t0, 0.5) and ref.blending
    start, on = ref.sample(t0), theta_d.sample(t0)
    assert start.angle == pytest.approx(0.5, abs=1e-12)
    assert derivatives(start)[1:] == pytest.approx(derivatives(on)[1:], abs=1e-12)   # theta_d's rates
    end = t0 + 0.5
    for t in (end - 1e-9, end, end + 0.2):          # C3 into theta_d: the offset and 3 derivatives vanish
        assert derivatives(ref.sample(t)) == pytest.approx(derivatives(theta_d.sample(t)), abs=1e-5)
    assert not ref.blending and ref.joins == 1


def test_the_blend_derivatives_are_its_own_and_it_stays_between_the_joint_and_theta_d():
    ref = _joined()
    ref.join(0.2, -0.3)
    d0 = -0.3 - ref.trajectory.sample(0.2).angle
    for t in [0.2 + 0.5 * i / 40 for i in range(1, 40)]:
        lo, mid, hi = ref.sample(t - H), ref.sample(t), ref.sample(t + H)
        for d in range(3):
            numeric = (derivatives(hi)[d] - derivatives(lo)[d]) / (2 * H)
            assert numeric == pytest.approx(derivatives(mid)[d + 1], rel=1e-5, abs=1e-5), (t, d)
        offset = mid.angle - ref.trajectory.sample(t).angle
        assert d0 <= offset <= 0.0                   # no overshoot beyond the joint or theta_d


def test_a_joint_on_theta_d_is_joined_directly_and_a_far_one_no_faster_than_the_velocity_bound():
    ref = _joined(threshold_deg=1.0)
    on = ref.trajectory.sample(0.0)
    assert not ref.join(0.0, on.angle + 0.9 * DEG)              # within the threshold: theta_d
    assert derivatives(ref.sample(0.1)) == derivatives(ref.trajectory.sample(0.1))
    assert not _joined(duration=0.0).join(0.0, 1.0)             # rejoin_time 0: off
    # 60 deg off: 35/16 * 1.047 rad / 1 rad/s = 2.29 s instead of 0.5 s
    ref.join(0.0, on.angle + 60 * DEG)
    times = [i * 1e-3 for i in range(3000)]
    offset_speed = [abs(ref.sample(t).velocity - ref.trajectory.sample(t).velocity) for t in times]
    assert max(offset_speed) == pytest.approx(1.0, rel=1e-3)
    assert ref.blending is False and times[[i for i, v in enumerate(offset_speed) if v > 0][-1]] == \
        pytest.approx(SMOOTH_STEP_PEAK_SLOPE * 60 * DEG, abs=2e-3)


def test_a_join_far_from_the_blend_replaces_it_and_one_near_it_lets_it_go_on():
    ref = _joined()
    ref.join(0.0, 0.4)
    ref.join(0.1, -0.2)
    assert ref.sample(0.1).angle == pytest.approx(-0.2) and ref.joins == 2
    near = ref.sample(0.2).angle + 0.5 * DEG
    assert not ref.join(0.2, near) and ref.blending and ref.joins == 2
    assert ref.sample(0.2).angle == pytest.approx(near - 0.5 * DEG)
