"""The Numba fast core (core/fast) follows the scalar reference simulate() on every law and option."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from circhyd_ros.core.closed_loop import SERIES, ExperimentConfig, simulate
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.fast.plant import CONSTANT_NAMES, plant_constants
from circhyd_ros.core.fast.simulate import simulate_fast
from circhyd_ros.core.params import FilterParameters, PlantParameters, ReferenceParameters, SensorParameters

DURATION = 1.5      # s: the adaptation, integral, filter and stiffness paths all run within it
ANGLE_TOLERANCE = 1.0e-9   # rad


def _agree(config: ExperimentConfig) -> None:
    reference, fast = simulate(config), simulate_fast(config)
    assert set(fast.series) == set(SERIES)
    angle_error = np.max(np.abs(fast["angle"] - reference["angle"]))
    assert angle_error <= ANGLE_TOLERANCE, f"angle differs by {angle_error:g} rad"
    for name in SERIES:
        np.testing.assert_allclose(fast[name], reference[name], rtol=1.0e-9, atol=1.0e-9, equal_nan=True,
                                   err_msg=name)
    assert fast.metrics.keys() == reference.metrics.keys()
    for key, value in reference.metrics.items():
        np.testing.assert_allclose(fast.metrics[key], value, rtol=1.0e-9, atol=1.0e-12, err_msg=key) \
            if not isinstance(value, str) else None
    assert fast.metrics["controller"] == reference.metrics["controller"]


def _config(law: str = "afsmc", **changes) -> ExperimentConfig:
    return dataclasses.replace(ExperimentConfig(law=law, duration=DURATION), **changes)


def _law(law: str, **changes) -> ExperimentConfig:
    config = _config(law)
    params = config.controller_params.updated(changes)
    return dataclasses.replace(config, controllers={**config.controllers, law: params})


@pytest.mark.parametrize("law", list(LAWS))
def test_every_law_agrees_with_the_scalar_core(law):
    _agree(_config(law))


@pytest.mark.parametrize("changes", [
    {"integral_gain": 0.0},
    {"desired_compensation": True},
    {"adaptation_filter_hz": 0.0, "adaptation_dead_zone": 0.0},
    {"sigma_modification": 2.0, "e_modification": 0.0},
    {"boundary_layer": 0.0},
    {"sliding_rate_time_constant": 0.0, "gamma_2": 3.0e-4},
    {"composite_gain": 2.0e7, "gamma_3": 2.3e-9, "prediction_disturbance_gain": 3.0e-6},
    {"composite_gain": 1.0e6, "prediction_normalization": 0.0, "prediction_filter_hz": 80.0, "prediction_memory": 0.0,
     "adaptation_filter_hz": 0.0},
], ids=lambda c: ",".join(c))
def test_every_afsmc_option_agrees(changes):
    _agree(_law("afsmc", **changes))


@pytest.mark.parametrize("law,changes", [
    ("asmc", {"integral_gain": 1.0e5, "desired_compensation": True, "sigma_modification": 1.0}),
    ("asmc", {"composite_gain": 1.0e6, "desired_compensation": True}),
    ("smc", {"integral_gain": 1.0e5, "boundary_layer": 0.0}),
    ("pid", {"kd": 0.02, "output_limit": 1.0}),
])
def test_options_of_the_other_laws_agree(law, changes):
    _agree(_law(law, **changes))


@pytest.mark.parametrize("reference", [
    ReferenceParameters(kind="step", step_start=0.2, step_duration=0.5),
    ReferenceParameters(kind="gait", gait_period=1.2),
    ReferenceParameters(kind="sines", sines_amplitudes_deg=[10.0, 3.0], sines_frequencies_hz=[0.5, 2.0],
                        sines_phases=[0.0, 1.0], offset_deg=5.0),
], ids=lambda r: r.kind)
def test_every_trajectory_agrees(reference):
    _agree(_config(reference=reference))


def test_levant_differentiator_and_exact_sensor_agree():
    _agree(_config(filter=FilterParameters(method="levant"),
                   sensor=SensorParameters(adc_bits=32, noise_std=0.0, seed=1)))


def test_a_new_sensor_seed_gives_new_noise_on_both_paths():
    _agree(_config(sensor=SensorParameters(seed=7, noise_std=2.0e-4)))


@pytest.mark.parametrize("changes", [
    {"servo_valve_dynamics": True},
    {"coulomb_friction": 2.0, "static_friction": 3.0, "disturbance_amplitude": 5.0, "payload_mass_kg": 10.0},
], ids=["servo_valve", "friction_disturbance_payload"])
def test_plant_options_agree(changes):
    _agree(_config(plant=PlantParameters().updated(changes)))


def test_end_stop_contact_and_stiff_resteps_agree():
    """A PID pushing the joint into its end stop at a saturated valve: contact torque and the
    plant's stiffness re-stepping (hundreds of sub-steps per sample) both run."""
    config = _law("pid", kp=400.0, ki=0.0)
    config = dataclasses.replace(config, reference=ReferenceParameters(kind="step", step_from_deg=0.0,
                                                                       step_to_deg=58.0, step_start=0.0,
                                                                       step_duration=0.05))
    reference = simulate(config)
    assert reference["angle"].max() > PlantParameters().end_stop_max
    _agree(config)


def test_the_reduced_model_is_refused_with_a_clear_error():
    with pytest.raises(ValueError, match="nonlinear plant only"):
        simulate_fast(_config(plant_model="reduced"))


def test_the_plant_constants_are_the_reference_closures():
    constants = dict(zip(CONSTANT_NAMES, plant_constants(PlantParameters(payload_mass_kg=10.0))))
    p = PlantParameters(payload_mass_kg=10.0)
    assert constants["mgl"] == p.payload_mass_kg * p.gravity * p.payload_lever_arm
    assert constants["ps"] == p.supply_pressure and constants["servo"] == 0.0
