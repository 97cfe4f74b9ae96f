"""CompiledPlant steps as NonlinearPlant does, to the bit, on every plant option."""
from __future__ import annotations

import dataclasses
import random

import pytest

from circhyd_ros.core.fast.stepper import CompiledPlant
from circhyd_ros.core.params import PlantParameters, TimingParameters
from circhyd_ros.core.plant import NonlinearPlant

OPTIONS = {
    "defaults": {},
    "payload and disturbance": {"payload_mass_kg": 10.0, "disturbance_amplitude": 2.0},
    "friction": {"coulomb_friction": 1.5, "static_friction": 2.5},
    "servo valve": {"servo_valve_dynamics": True},
}


@pytest.mark.parametrize("option", list(OPTIONS))
def test_compiled_plant_equals_the_scalar_plant(option):
    params = dataclasses.replace(PlantParameters(), **OPTIONS[option])
    timing = TimingParameters()
    scalar, compiled = NonlinearPlant(params, timing), CompiledPlant(params, timing)
    assert compiled.state() == scalar.state()
    rng = random.Random(7)
    for k in range(1500):
        # random commands, held saturated for a while (the joint runs into an end stop:
        # the stiff pressures make the step re-sample with more sub-steps), sometimes a hold
        command = 10.0 if k < 400 else rng.uniform(-12.0, 12.0)
        delay = None if k % 3 else rng.uniform(0.0, timing.sample_period)
        if k % 97 == 5:
            scalar.hold(command)
            compiled.hold(command)
            assert compiled.state() == scalar.state()
            continue
        assert compiled.step(command, delay) == scalar.step(command, delay), (option, k)
    assert compiled.time == scalar.time


def test_parameters_changed_between_samples_apply_to_the_compiled_step():
    scalar, compiled = NonlinearPlant(), CompiledPlant()
    for plant in (scalar, compiled):
        plant.step(2.0)
        plant.set_params(dataclasses.replace(plant.params, payload_mass_kg=5.0))
    for _ in range(50):
        assert compiled.step(3.0) == scalar.step(3.0)
