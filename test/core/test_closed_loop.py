"""The deterministic closed loop simulate(ExperimentConfig)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from circhyd_ros.core.closed_loop import SERIES, ExperimentConfig, simulate
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.control.afsmc import AfsmcParameters
from circhyd_ros.core.control.asmc import AsmcParameters
from circhyd_ros.core.control.pid import PidParameters
from circhyd_ros.core.control.smc import SmcParameters
from circhyd_ros.core.params import FilterParameters, ReferenceParameters, SensorParameters, TimingParameters

PAPER_SINE = ReferenceParameters(kind="sine", amplitude_deg=20.0, frequency_hz=0.25, offset_deg=0.0)
EXACT_SENSOR = SensorParameters(adc_bits=32, noise_std=0.0, seed=1)
TIMING = TimingParameters(sample_period=1.0e-3, computation_delay=2.0e-4)
TRACKING = FilterParameters(method="tracking", bandwidth_hz=40.0)

# The gains of Sec. IV-B (c1, c2, k_s, eta_s, gamma_i) with Table 3's phi_1, phi_2 and a phi_3
# start and range around the 4.8e-4 that Table 2 implies.
PAPER_AFSMC = AfsmcParameters(
    c1=38000.0, c2=600.0, switching_gain=0.01, boundary_layer=0.5,
    phi_1_initial=1.1e-6, phi_2_initial=0.37, phi_3_initial=9.6e-4,
    gamma_1=1.0e-17, gamma_2=3.0e-8, gamma_3=1.0e-8, adaptation_dead_zone=0.0,
    phi_1_min=1.1e-7, phi_1_max=1.1e-5, phi_2_min=0.037, phi_2_max=3.7, phi_3_min=4.8e-5, phi_3_max=9.6e-2,
    sliding_surface_scale=50.0, sliding_rate_scale=5000.0, gain_min=1.0e-5, gain_max=5.0e-5,
    sliding_rate_time_constant=2.0e-3).validated()
SLIDING = dict(c1=3600.0, c2=120.0, switching_gain=5.0e-3, boundary_layer=0.5,
               phi_1_initial=1.1e-6, phi_2_initial=0.37, phi_3_initial=4.8e-4)
CONTROLLERS = {
    "afsmc": PAPER_AFSMC,
    "asmc": AsmcParameters(**SLIDING, proportional_gain=2.0e-4, gamma_1=1.0e-12, gamma_2=1.0e-7, gamma_3=1.0e-10,
                           phi_1_min=1.1e-7, phi_1_max=1.1e-5, phi_2_min=0.037, phi_2_max=3.7,
                           phi_3_min=4.8e-5, phi_3_max=4.8e-3, adaptation_dead_zone=0.0).validated(),
    "smc": SmcParameters(**SLIDING, proportional_gain=2.0e-4).validated(),
    "pid": PidParameters(kp=40.0, ki=100.0, kd=0.2, derivative_time_constant=2.0e-3, output_limit=10.0).validated(),
}


def config(plant_params, law="afsmc", duration=6.0, **kw):
    values = dict(law=law, duration=duration, plant=plant_params(), timing=TIMING, sensor=EXACT_SENSOR,
                  filter=TRACKING, reference=PAPER_SINE, controllers=dict(CONTROLLERS), plant_model="reduced")
    values.update(kw)
    return ExperimentConfig(**values)


def test_afsmc_tracks_the_papers_sine_on_the_reduced_model(plant_params):
    """On the exact model (9) with near-exact sensing the paper's AFSMC tracks far inside the
    +-0.8 deg the paper measured on hardware."""
    result = simulate(config(plant_params))
    m = result.metrics
    assert m["finite"] and m["window_start_s"] == pytest.approx(3.0)
    assert m["max_abs_error_deg"] < 0.05
    assert m["rms_error_deg"] < 0.02
    assert m["saturation_fraction"] == 0.0
    assert np.max(np.abs(result["reference"])) == pytest.approx(20.0 * math.pi / 180.0, rel=1e-6)


@pytest.mark.parametrize("law", [law for law in LAWS if law != "afsmc"])      # afsmc: the test above
def test_every_law_runs_the_reduced_model_stably(plant_params, law):
    m = simulate(config(plant_params, law=law, duration=2.0)).metrics
    assert m["finite"] and m["controller"] == law
    assert m["max_abs_error_deg"] < 1.0 and m["saturation_fraction"] == 0.0


def test_a_run_is_deterministic(plant_params):
    noisy = SensorParameters(adc_bits=16, noise_std=5.0e-5, seed=9)
    cfg = config(plant_params, duration=0.5, plant_model="nonlinear", sensor=noisy)
    a, b = simulate(cfg), simulate(cfg)
    assert np.array_equal(a["command"], b["command"])
    assert np.array_equal(a["angle"], b["angle"])
    other = simulate(config(plant_params, duration=0.5, plant_model="nonlinear",
                            sensor=SensorParameters(adc_bits=16, noise_std=5.0e-5, seed=10)))
    assert not np.array_equal(a["command"], other["command"])       # the seed does enter


def test_series_and_metrics_are_complete(plant_params):
    cfg = config(plant_params, duration=1.0, plant_model="nonlinear")
    calls = []
    result = simulate(cfg, progress=calls.append)
    assert set(result.series) == set(SERIES)
    assert all(len(v) == cfg.samples == 1000 for v in result.series.values())
    assert result["time"][1] - result["time"][0] == pytest.approx(TIMING.sample_period)
    assert np.all(np.isfinite(result["pressure_1"]))
    expected = {"window_start_s", "max_abs_error_deg", "rms_error_deg", "iae_deg_s", "rms_u_v", "max_abs_u_v",
                "saturation_fraction", "chattering_v_per_step", "samples", "finite", "controller", "payload_kg",
                "duration_s", "phi_hat_final", "k_fs_final"}
    assert expected <= set(result.metrics)
    assert result.metrics["phi_hat_final"] == [result[f"phi_hat_{i}"][-1] for i in (1, 2, 3)]
    assert calls == [1.0]


def test_the_reduced_model_has_no_pressures(plant_params):
    result = simulate(config(plant_params, duration=0.2))
    assert np.all(np.isnan(result["pressure_1"]))
    assert np.all(np.isfinite(result["x3"]))


def test_the_measured_angle_is_the_sensor_reading(plant_params):
    coarse = SensorParameters(adc_bits=8, range_min=-math.pi, range_max=math.pi, noise_std=0.0)
    result = simulate(config(plant_params, duration=0.3, sensor=coarse))
    q = 2 * math.pi / 256
    assert np.max(np.abs(result["measured_angle"] - result["angle"])) <= 0.5 * q + 1e-12


def test_experiment_config_is_validated(plant_params):
    with pytest.raises(ValueError, match="unknown controller law 'lqr'"):
        config(plant_params, law="lqr")
    for bad in (0.0, -1.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="duration must be a positive number"):
            config(plant_params, duration=bad)
    with pytest.raises(ValueError, match="plant_model must be 'nonlinear' or 'reduced'"):
        config(plant_params, plant_model="linear")


def test_experiment_metrics_leave_out_the_samples_a_run_does_not_hold():
    """A real-time ROS run skips the samples of ticks a stalled plant missed (NaN in its series)."""
    from circhyd_ros.core.closed_loop import experiment_metrics
    from circhyd_ros.core.metrics import tracking_metrics

    config = ExperimentConfig(law="pid", duration=0.4)
    full = simulate(config)
    series = {k: np.array(v, dtype=float) for k, v in full.series.items()}
    present = np.ones(config.samples, dtype=bool)
    present[250:290] = False            # a stall inside the evaluation window (t >= 0.2 s) ...
    present[-5:] = False                # ... and at the very end (the window stays that of 0.4 s)
    for key in SERIES:
        if key != "time":
            series[key][~present] = math.nan
    metrics = experiment_metrics(config, series, present)
    t = series["time"][present]
    expected = tracking_metrics(t, series["reference"][present], series["angle"][present],
                                series["command"][present], config.plant.valve_limit, window_start=0.2)
    assert {k: metrics[k] for k in expected} == expected
    assert metrics["finite"] and metrics["samples_missing"] == 45 and metrics["samples"] == 200 - 45
    assert metrics["phi_hat_final"] == [float(series[f"phi_hat_{i}"][-6]) for i in (1, 2, 3)]
    assert experiment_metrics(config, full.series) == full.metrics      # no mask: as before
    with pytest.raises(ValueError, match="no sample"):
        experiment_metrics(config, series, np.zeros(config.samples, dtype=bool))
