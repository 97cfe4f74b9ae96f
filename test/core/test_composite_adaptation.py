"""Composite (prediction-error) adaptation: phi_hat identifies the model (9) on an exciting trajectory.

Deterministic pure-core runs (lock-step, 1 ms) on the reduced model (9) itself, whose phi is
exactly the truth ``generalized_parameters`` of the plant and payload, with the parameters of
config/identification.yaml.  The nonlinear plant is not (9) with Table 2's phi (see
docs/robustness.md, "Identification: composite adaptation"); the fast core's agreement with
this scalar code, option on, is in test_fast_core.py.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from circhyd_ros.core.closed_loop import ExperimentConfig, default_controller_parameters, simulate
from circhyd_ros.core.config_files import load_groups
from circhyd_ros.core.control.afsmc import AfsmcParameters
from circhyd_ros.core.control.registry import make_controller, parameter_groups
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.params import ParameterError, PlantParameters, ReferenceParameters
from circhyd_ros.core.plant import generalized_parameters
from circhyd_ros.core.reference import ReferenceSample, trajectory_from_params
from circhyd_ros.report.robustness import TRAJECTORIES

IDENTIFICATION_FILE = Path(__file__).resolve().parents[2] / "config" / "identification.yaml"


def identification_parameters(**changes) -> AfsmcParameters:
    """AFSMC's defaults with config/identification.yaml (and ``changes``) applied."""
    return load_groups([IDENTIFICATION_FILE], "controller", parameter_groups())["afsmc"].updated(changes)


def _run(trajectory: str, payload_kg: float, params: AfsmcParameters) -> tuple[np.ndarray, float]:
    """(phi_hat - phi) / phi at 5 s, 10 s and 20 s (rows), and max |e| over 10-20 s (deg)."""
    reference = ReferenceParameters().updated(TRAJECTORIES[trajectory])
    start = trajectory_from_params(reference).sample(0.0).angle
    config = ExperimentConfig(law="afsmc", duration=20.0, plant_model="reduced",
                              plant=PlantParameters(payload_mass_kg=payload_kg, initial_angle=start),
                              reference=reference, controllers={**default_controller_parameters(), "afsmc": params})
    result = simulate(config)
    g = generalized_parameters(config.plant)
    truth = np.array([g.phi_1, g.phi_2, g.phi_3])
    samples = [5000, 10000, len(result["time"]) - 1]
    phi_hat = np.array([[result[f"phi_hat_{i}"][k] for i in (1, 2, 3)] for k in samples])
    error = np.abs(result["reference"] - result["angle"])[result["time"] >= 10.0].max()
    return phi_hat / truth - 1.0, float(np.degrees(error))


@pytest.mark.parametrize("payload_kg", [0.0, 10.0])
def test_an_exciting_trajectory_brings_each_phi_hat_within_20_percent_by_20_s(payload_kg):
    relative, error = _run("multisine_2.5hz", payload_kg, identification_parameters())
    assert np.all(np.abs(relative[-1]) < 0.2), relative
    assert error < 0.1


def test_without_the_composite_term_phi_hat_3_stays_far_from_the_truth():
    """(19) alone needs no truth to make s small: with 10 kg phi_hat_3 stays near its start, 7 times too small."""
    relative, _ = _run("multisine_2.5hz", 10.0, identification_parameters(composite_gain=0.0))
    assert relative[-1, 2] < -0.5, relative


def test_a_single_sine_does_not_identify_the_three_parameters():
    """The paper's sine excites one frequency: there u = (phi_2 - w^2 phi_1) dtheta + (phi_3 - d_1 / w^2)
    d2theta + d_0 fixes two combinations of the five estimates.  With 10 kg phi_hat fits the data and
    tracks as well as on the multi-sine, but phi_hat_3 stays near its start, far from the truth."""
    params = identification_parameters()
    sine, sine_error = _run("paper_sine", 10.0, params)
    multisine, multisine_error = _run("multisine_2.5hz", 10.0, params)
    assert abs(multisine[-1, 2]) < 0.2, multisine
    assert sine[-1, 2] < -0.5, sine
    assert sine_error <= multisine_error


def test_the_composite_term_is_off_by_default_and_validated():
    assert AfsmcParameters().composite_gain == 0.0                   # off: (19) as printed
    with pytest.raises(ParameterError, match="composite_gain"):
        AfsmcParameters().updated({"composite_gain": -1.0})


def test_the_composite_term_moves_phi_hat_inside_the_dead_zone_and_reset_memory_keeps_it():
    params = AfsmcParameters().updated({"adaptation_dead_zone": 1.0e6, "e_modification": 0.0})
    off = make_controller("afsmc", params)
    on = make_controller("afsmc", params.updated({"composite_gain": 1.0e7, "prediction_disturbance_gain": 1.0e-6}))
    reference = ReferenceSample(0.1, 0.0, 0.0, 0.0)
    for k in range(300):        # a joint accelerating away: u does not match (9) with phi(0)
        estimate = StateEstimate(0.5e-3 * k * k * 1.0e-3, 1.0e-3 * k, 1.0)
        off.update(estimate, reference)
        on.update(estimate, reference)
    assert off.phi_hat == [params.phi_1_initial, params.phi_2_initial, params.phi_3_initial]   # s in the dead zone
    assert on.phi_hat != off.phi_hat and on.disturbance_hat != [0.0, 0.0]
    learnt = (list(on.phi_hat), list(on.disturbance_hat))
    on.reset_memory()
    assert (on.phi_hat, on.disturbance_hat) == learnt
    on.reset()
    assert on.disturbance_hat == [0.0, 0.0]


def test_switching_the_composite_term_on_at_run_time_restarts_its_filters():
    params = AfsmcParameters()
    controller = make_controller("afsmc", params.updated({"composite_gain": 1.0e7}))
    controller.update(StateEstimate(0.0, 0.0, 0.0), ReferenceSample(0.1, 0.0, 0.0, 0.0))
    assert controller._prediction_inputs is not None
    controller.set_params(params.updated({"composite_gain": 1.0e7, "gamma_1": 2.0e-11}))
    assert controller._prediction_inputs is not None            # other gains: the filters go on
    controller.set_params(params)
    assert controller._prediction_inputs is None
