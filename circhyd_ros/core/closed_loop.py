"""Deterministic closed loop at the sample rate: plant, sensor, filter, controller (Sec. IV setup).

At each sample t_k the sensor reads the true angle, the filter gives x1, x2, x3, the control step
(:func:`~circhyd_ros.core.control.step.control_step`, as in the controller node) computes u_k
on the reference the node tracks (:class:`~circhyd_ros.core.reference.JoinedReference`, joined
at the first estimate), and u_k acts on the valve from t_k + computation_delay (a sub-step
boundary) until the next command: the same timing the ROS graph has in lock-step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from .control.base import Controller
from .control.registry import LAWS, law_class, make_controller
from .control.step import DIAGNOSTIC_FIELDS, control_step
from .differentiators import make_differentiator
from .metrics import evaluation_start, tracking_metrics
from .params import (FilterParameters, ParameterGroup, PlantParameters, ReferenceParameters,
                     SensorParameters, TimingParameters)
from .plant import NonlinearPlant, ReducedPlant, generalized_parameters
from .reference import JoinedReference
from .sensor import AngleSensor


def default_controller_parameters() -> dict[str, ParameterGroup]:
    """Tuned defaults of every law."""
    return {law: cls.parameter_class() for law, cls in LAWS.items()}


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that defines one closed-loop run."""

    law: str = "afsmc"
    duration: float = 40.0
    plant: PlantParameters = field(default_factory=PlantParameters)
    timing: TimingParameters = field(default_factory=TimingParameters)
    sensor: SensorParameters = field(default_factory=SensorParameters)
    filter: FilterParameters = field(default_factory=FilterParameters)
    reference: ReferenceParameters = field(default_factory=ReferenceParameters)
    controllers: dict = field(default_factory=default_controller_parameters)
    plant_model: str = "nonlinear"   # or "reduced": the model (9)

    def __post_init__(self):
        law_class(self.law)                 # ValueError naming the laws if unknown
        if not (math.isfinite(self.duration) and self.duration > 0.0):
            raise ValueError(f"duration must be a positive number of seconds (got {self.duration!r})")
        if self.plant_model not in ("nonlinear", "reduced"):
            raise ValueError(f"plant_model must be 'nonlinear' or 'reduced' (got {self.plant_model!r})")

    @property
    def controller_params(self) -> ParameterGroup:
        return self.controllers.get(self.law) or law_class(self.law).parameter_class()

    @property
    def samples(self) -> int:
        return int(round(self.duration / self.timing.sample_period))


SERIES = ("time", "reference", "reference_velocity", "reference_acceleration", "reference_jerk",
          "angle", "velocity", "acceleration", "measured_angle", "x1", "x2", "x3", "command", "unsaturated",
          "error", "sliding_surface", "sliding_surface_rate", "phi_hat_1", "phi_hat_2", "phi_hat_3",
          "proportional_gain", "equivalent", "approaching", "pressure_1", "pressure_2", "load_torque",
          "spool_position", "applied_command")
#: The series the control step's diagnostics row fills (named as its elements), and the others.
_CONTROL_SERIES = DIAGNOSTIC_FIELDS[2:]
_STATE_SERIES = tuple(name for name in SERIES if name not in _CONTROL_SERIES)


@dataclass
class SimulationResult:
    """Time series (numpy arrays named as :data:`SERIES`) and the run's metrics."""

    config: ExperimentConfig
    series: dict[str, np.ndarray]
    metrics: dict

    def __getitem__(self, name: str) -> np.ndarray:
        return self.series[name]


def build_plant(config: ExperimentConfig):
    if config.plant_model == "reduced":
        return ReducedPlant(config.plant, config.timing)
    return NonlinearPlant(config.plant, config.timing)


def simulate(config: ExperimentConfig, progress: Callable[[float], None] | None = None,
             controller: Controller | None = None) -> SimulationResult:
    """Run ``config`` to the end; ``progress(fraction)`` is called about every simulated second.

    A non-finite command of the law ends the run with ValueError (the plant cannot apply it).
    """
    T = config.timing.sample_period
    plant = build_plant(config)
    sensor = AngleSensor(config.sensor)
    estimator = make_differentiator(T, config.filter)
    reference = JoinedReference.from_params(config.reference)
    if controller is None:
        controller = make_controller(config.law, config.controller_params, T, config.plant.valve_limit)
    n = config.samples
    rows = {name: [0.0] * n for name in SERIES}
    nonlinear = isinstance(plant, NonlinearPlant)
    truth = plant.state() if nonlinear else None
    every = max(1, int(round(1.0 / T)))
    for k in range(n):
        t = k * T
        if nonlinear:
            angle, velocity, accel = truth.angle, truth.velocity, truth.acceleration
        else:
            angle, velocity, accel = plant.states
        y = sensor.read(angle)
        est = estimator.update(y)
        if k == 0:           # the controller joins the joint where it starts (a no-op on theta_d(0))
            reference.join(t, est.angle)
        sample = control_step(controller, est, reference.sample(t))
        if sample.law_non_finite:
            raise ValueError(f"valve command must be finite (got {sample.output.command!r})")
        r = (t, angle, velocity, accel, y, est.angle, est.velocity, est.acceleration,
             *((truth.pressure_1, truth.pressure_2, truth.load_torque, truth.spool_position,
                truth.applied_command) if truth else (math.nan,) * 5))
        for name, value in zip(_STATE_SERIES, r):
            rows[name][k] = value
        for name, value in zip(_CONTROL_SERIES, sample.diagnostics_row(0.0, 0.0)[2:]):
            rows[name][k] = value
        if nonlinear:
            truth = plant.step(sample.command)
        else:
            plant.step(sample.command)
        if progress is not None and (k + 1) % every == 0:
            progress((k + 1) / n)
    series = {name: np.asarray(v) for name, v in rows.items()}
    return SimulationResult(config, series, experiment_metrics(config, series))


def experiment_metrics(config: ExperimentConfig, series: dict[str, np.ndarray],
                       present: np.ndarray | None = None) -> dict:
    """:func:`~circhyd_ros.core.metrics.tracking_metrics` of a run plus what identifies it.

    ``present``: which samples the run holds (a real-time ROS run skips the samples of ticks a
    stalled plant missed); the others are left out and counted in ``samples_missing``, and the
    evaluation window is that of the configured duration.
    """
    if present is not None and not present.any():
        raise ValueError("the run holds no sample")
    keep = slice(None) if present is None else present
    metrics = tracking_metrics(series["time"][keep], series["reference"][keep], series["angle"][keep],
                               series["command"][keep], config.plant.valve_limit,
                               window_start=None if present is None else evaluation_start(config.duration))
    if present is not None:
        metrics["samples_missing"] = int(present.size - np.count_nonzero(present))
    truth = generalized_parameters(config.plant)
    phi_true = (truth.phi_1, truth.phi_2, truth.phi_3)
    phi_final = [float(series[f"phi_hat_{i}"][keep][-1]) for i in (1, 2, 3)]
    metrics.update({
        "controller": config.law,
        "payload_kg": config.plant.payload_mass_kg,
        "duration_s": config.duration,
        "phi_hat_final": phi_final,
        "phi_true": list(phi_true),          # phi of (9) for this plant and payload
        "phi_hat_relative_error_final": [abs(h - v) / v for h, v in zip(phi_final, phi_true)],
        "k_fs_final": float(series["proportional_gain"][keep][-1]),
    })
    return metrics
