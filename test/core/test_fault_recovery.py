"""Recovery after faults in the pure core: a 2 s gap of estimates and a 3 s load burst (issue 15.6).

The loop is the pure core's (plant, A/D, filter, control_step) with the controller node's fault
rules: no estimates -> the valve at null (the node's watchdog); estimates back after a jump ->
reset_memory, FaultRecovery.fault and a rejoin (JoinedReference.join: the node's history reset).
The load burst: the controller runs only every ``stall`` samples, on the ten latest estimates at
once (a keep-last-10 queue), the plant holding its last command in between.  e is against the
reference commanded (the joined one, as the node publishes it).  Goal: |e| < 1 deg from 1 s after
the input returns, and from 5 s on (theta_d again) within 1.5 x the max |e| of a run without the
fault over the same time.
"""
from __future__ import annotations

import functools
import math

import pytest

from circhyd_ros.core.closed_loop import ExperimentConfig, build_plant
from circhyd_ros.core.control.recovery import FaultRecovery
from circhyd_ros.core.control.registry import make_controller
from circhyd_ros.core.control.step import control_step
from circhyd_ros.core.differentiators import make_differentiator
from circhyd_ros.core.params import ReferenceParameters
from circhyd_ros.core.reference import JoinedReference
from circhyd_ros.core.sensor import AngleSensor

FAULT_START, END = 4.0, 15.0
FAULT_LENGTH = {"gap": 2.0, "burst": 3.0}


@functools.lru_cache(maxsize=None)
def run(law: str, fault: str, length: float, *, recovery: bool = True, rejoin_time: float = 0.5
        ) -> dict[str, float]:
    """Max |e| (deg) over [1, 5) s (``after_1s``) and [5, 8) s (``after_5s``) after the fault
    ("gap", "burst" or "none") of ``length`` s from FAULT_START ended, max |u| (V) from then on
    (``command_after``) and max |theta_d - reference| (deg) from 5 s on (``blend_after_5s``)."""
    fault_end = FAULT_START + length
    cfg = ExperimentConfig(law=law, duration=END,
                           reference=ReferenceParameters().updated({"rejoin_time": rejoin_time}))
    T = cfg.timing.sample_period
    plant, sensor = build_plant(cfg), AngleSensor(cfg.sensor)
    estimator, reference = make_differentiator(T, cfg.filter), JoinedReference.from_params(cfg.reference)
    law_ = make_controller(law, cfg.controller_params, T, cfg.plant.valve_limit)
    rec = FaultRecovery(law_)
    truth, u, queue, last_k = plant.state(), 0.0, [], None
    worst = {"after_1s": 0.0, "after_5s": 0.0, "command_after": 0.0, "blend_after_5s": 0.0}
    for k in range(round(END / T)):
        t = k * T
        queue = (queue + [(k, estimator.update(sensor.read(truth.angle)))])[-10:]
        in_fault = fault != "none" and FAULT_START <= t < fault_end
        if fault == "gap" and in_fault:
            u, queue = 0.0, []                    # no estimates: the watchdog nulls the valve
        elif not in_fault or k % 50 == 0:         # "burst": the controller runs every 50 samples
            for kk, est in (queue if in_fault else queue[-1:]):
                if last_k is not None and kk - last_k > 6:      # a jump: the node's history reset
                    law_.reset_memory()
                    if recovery:
                        rec.fault()
                    reference.join(kk * T, est.angle)
                sample = control_step(law_, est, reference.sample(kk * T))
                rec.step(sample.output.error, abs(sample.output.unsaturated) >= law_.valve_limit)
                if not recovery:
                    rec.recovering = False
                u, last_k = sample.command, kk
            queue = []
        r = reference.sample(t)
        e = abs(math.degrees(r.angle - truth.angle))
        since = t - fault_end
        if since >= 0.0:
            worst["command_after"] = max(worst["command_after"], abs(u))
        if since >= 5.0:
            theta_d = reference.trajectory.sample(t).angle
            worst["blend_after_5s"] = max(worst["blend_after_5s"], abs(math.degrees(theta_d - r.angle)))
        key = ("after_1s" if 1.0 <= since < 5.0
               else "after_5s" if 5.0 <= since < 8.0 else None)
        if key:
            worst[key] = max(worst[key], e)
        truth = plant.step(u)
    return worst


@pytest.mark.parametrize("law, fault", [("afsmc", "gap"), ("afsmc", "burst"), ("asmc", "burst")])
def test_the_loop_returns_to_its_accuracy_after_a_fault(law, fault):
    worst, steady = run(law, fault, FAULT_LENGTH[fault]), run(law, "none", FAULT_LENGTH[fault])
    assert worst["after_1s"] < 1.0, worst
    assert worst["after_5s"] <= 1.5 * steady["after_5s"] + 0.05, (worst, steady)
    assert worst["blend_after_5s"] == 0.0, worst                 # the rejoin is over: theta_d again
    assert worst["command_after"] < 1.0, worst                  # the joint is not pulled back (rejoin)


def test_without_the_rejoin_the_end_of_a_burst_is_answered_with_the_full_valve():
    # The joint held off the reference during the burst is pulled back at once: 10 V.
    assert run("afsmc", "burst", 3.0, rejoin_time=0.0)["command_after"] >= 9.9


def test_without_the_checkpoint_the_burst_leaves_the_loop_degraded():
    # The cause (issue 15.6): the adaptation and the integral learn from the burst and from the
    # large error after it; phi_hat_1 reaches its projection bound and the error relapses seconds later.
    worst, steady = run("afsmc", "burst", 3.0, recovery=False), run("afsmc", "none", 3.0)
    assert worst["after_5s"] > 1.5 * steady["after_5s"] + 0.05 or worst["after_1s"] >= 1.0, (worst, steady)
