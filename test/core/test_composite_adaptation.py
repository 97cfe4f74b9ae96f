"""Composite (prediction-error) adaptation: phi_hat identifies the model (9) on an exciting trajectory.

Deterministic pure-core runs on the reduced model (9) itself, whose phi is exactly the truth
``generalized_parameters`` (no payload, so d_t = 0; no computation delay, so the held command is
the one that acted).  The estimate phi_hat_3 starts four times the truth.
"""
from __future__ import annotations

import numpy as np
import pytest

from circhyd_ros.core.closed_loop import ExperimentConfig, default_controller_parameters, simulate
from circhyd_ros.core.params import ParameterError, PlantParameters, ReferenceParameters, TimingParameters
from circhyd_ros.core.control.afsmc import AfsmcParameters
from circhyd_ros.core.plant import generalized_parameters
from circhyd_ros.core.reference import trajectory_from_params
from circhyd_ros.report.robustness import TRAJECTORIES

#: The identification mode measured in docs/robustness.md ("Identification: composite adaptation").
IDENTIFICATION = {"composite_gain": 1.0e7, "prediction_filter_hz": 20.0, "gamma_3": 2.3e-9,
                  "phi_3_initial": 2.0e-3}


def _run(trajectory: str, **changes) -> tuple[np.ndarray, np.ndarray, float]:
    """Relative errors (phi_hat - phi) / phi at 20 s, phi_hat_3 at 5 s and 20 s, max |e| over 10-20 s (deg)."""
    controllers = default_controller_parameters()
    controllers["afsmc"] = controllers["afsmc"].updated({**IDENTIFICATION, **changes})
    reference = ReferenceParameters().updated(TRAJECTORIES[trajectory])
    start = trajectory_from_params(reference).sample(0.0).angle
    config = ExperimentConfig(law="afsmc", duration=20.0, plant_model="reduced",
                              plant=PlantParameters(initial_angle=start),
                              timing=TimingParameters(computation_delay=0.0), reference=reference,
                              controllers=controllers)
    result = simulate(config)
    g = generalized_parameters(config.plant)
    truth = np.array([g.phi_1, g.phi_2, g.phi_3])
    phi_hat = np.array([result[f"phi_hat_{i}"] for i in (1, 2, 3)])
    error = np.abs(result["reference"] - result["angle"])[result["time"] >= 10.0].max()
    return phi_hat[:, -1] / truth - 1.0, phi_hat[2, [5000, -1]], float(np.degrees(error))


def test_an_exciting_trajectory_identifies_phi_2_and_phi_3():
    relative, _, error = _run("multisine_2.5hz")
    assert abs(relative[1]) < 0.05 and abs(relative[2]) < 0.05, relative
    assert error < 0.05


def test_without_the_composite_term_phi_3_stays_where_it_started():
    relative, phi_3, _ = _run("multisine_2.5hz", composite_gain=0.0)
    assert relative[2] > 2.0, relative           # (19) alone: phi_hat_3 needs no truth to make s small
    assert phi_3[1] == pytest.approx(phi_3[0], rel=0.05)


def test_a_single_sine_does_not_identify_phi_3():
    """The paper's sine excites one frequency: two equations for three parameters.  phi_hat fits
    the data (the tracking is as good) but phi_hat_3 is left far from the truth."""
    relative, _, error = _run("paper_sine")
    assert relative[2] > 0.2, relative
    assert abs(relative[1]) < 0.05
    assert error < 0.05


def test_the_composite_gain_needs_no_third_derivative_and_validates():
    assert AfsmcParameters().composite_gain == 0.0                   # off: (19) as printed
    with pytest.raises(ParameterError, match="composite_gain"):
        AfsmcParameters().updated({"composite_gain": -1.0})


def test_the_composite_term_moves_phi_hat_only_when_on_and_reset_memory_clears_its_filters():
    from circhyd_ros.core.control.registry import make_controller
    from circhyd_ros.core.differentiators import StateEstimate
    from circhyd_ros.core.reference import ReferenceSample

    params = AfsmcParameters().updated({"adaptation_dead_zone": 1.0e6, "e_modification": 0.0})
    off = make_controller("afsmc", params)
    on = make_controller("afsmc", params.updated({"composite_gain": 1.0e7}))
    reference = ReferenceSample(0.0, 0.0, 0.0, 0.0)
    for k in range(200):    # a joint accelerating under 1 V: the prediction error is not zero
        estimate = StateEstimate(0.0, 0.01 * k, 1.0)
        off.update(estimate, reference)
        on.update(estimate, reference)
    assert off.phi_hat == [params.phi_1_initial, params.phi_2_initial, params.phi_3_initial]   # inside the dead zone
    assert on.phi_hat != off.phi_hat
    on.reset_memory()
    assert on._prediction_inputs is None
