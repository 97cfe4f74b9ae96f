"""The one control step: law -> non-finite guard and clamp -> diagnostics row."""
from __future__ import annotations

import math

import pytest

from circhyd_ros.core.control.base import ControlOutput, Controller
from circhyd_ros.core.control.pid import Pid, PidParameters
from circhyd_ros.core.control.registry import LAWS, make_controller
from circhyd_ros.core.control.step import DIAGNOSTIC_FIELDS, control_step
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.reference import ReferenceSample

REF = ReferenceSample(0.1, 0.2, 0.3, 0.4)
EST = StateEstimate(0.05, 0.1, -0.2)


class Scripted(Controller):
    """A law that returns the commands it is given, and counts its resets."""

    law = "scripted"
    summary = "scripted (test)"
    parameter_class = PidParameters

    def __init__(self, commands, valve_limit=2.0):
        self.commands, self.resets = list(commands), -1          # the constructor resets once
        super().__init__(None, 1.0e-3, valve_limit)

    def reset(self):
        self.resets += 1

    def update(self, estimate, reference):
        u = self.commands.pop(0)
        return ControlOutput(u, u, 0.5, 1.0, 2.0, (3.0, 4.0, 5.0), 6.0, 7.0, 8.0)


def test_the_row_holds_every_diagnostics_field_in_order():
    sample = control_step(Scripted([1.5]), EST, REF)
    row = sample.diagnostics_row(12, 345)
    assert len(row) == len(DIAGNOSTIC_FIELDS) == 17
    assert dict(zip(DIAGNOSTIC_FIELDS, row)) == {
        "stamp_sec": 12.0, "stamp_nanosec": 345.0, "command": 1.5, "unsaturated": 1.5, "error": 0.5,
        "sliding_surface": 1.0, "sliding_surface_rate": 2.0, "phi_hat_1": 3.0, "phi_hat_2": 4.0, "phi_hat_3": 5.0,
        "proportional_gain": 6.0, "equivalent": 7.0, "approaching": 8.0, "reference": 0.1,
        "reference_velocity": 0.2, "reference_acceleration": 0.3, "reference_jerk": 0.4}


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_non_finite_command_becomes_zero_volts_and_resets_the_law(bad):
    law = Scripted([bad, 1.0])
    sample = control_step(law, EST, REF)
    assert sample.command == 0.0 and sample.law_non_finite and law.resets == 1
    command, unsaturated = sample.diagnostics_row(0, 0)[2:4]
    assert command == 0.0 and (math.isnan(unsaturated) if math.isnan(bad) else unsaturated == bad)
    again = control_step(law, EST, REF)
    assert again.command == 1.0 and not again.law_non_finite and law.resets == 1


def test_scale_and_clamp_to_the_valve_limit():
    law = Scripted([5.0, 5.0, -5.0, 1.0], valve_limit=2.0)
    assert control_step(law, EST, REF).command == 2.0
    assert control_step(law, EST, REF, scale=0.25).command == 1.25          # scaled, then clamped
    assert control_step(law, EST, REF, scale=0.5).command == -2.0
    assert control_step(law, EST, REF, scale=0.0).command == 0.0


@pytest.mark.parametrize("law", list(LAWS))
def test_the_step_of_every_law_sends_the_laws_own_command(law):
    a, b = make_controller(law, valve_limit=3.0), make_controller(law, valve_limit=3.0)
    for k in range(5):
        est = StateEstimate(0.01 * k, 0.1, -0.3 * k)
        out = a.update(est, REF)
        sample = control_step(b, est, REF)
        assert sample.command == out.command and sample.output == out and not sample.law_non_finite


def test_pid_limit_is_the_lower_of_its_output_limit_and_the_valve_limit():
    pid = Pid(PidParameters(kp=1.0e4, ki=0.0, output_limit=1.0), valve_limit=3.0)
    assert control_step(pid, EST, REF).command == 1.0
