"""``simulate_fast(config)``: :func:`~circhyd_ros.core.closed_loop.simulate` on the Numba kernel of :mod:`.loop`.

Same :class:`~circhyd_ros.core.closed_loop.SimulationResult` (series and metrics); the
nonlinear plant only (``plant_model="reduced"`` is refused with ValueError).  The first call
in a fresh cache compiles the kernels (about 10 s of CPU); later processes load them from
``__pycache__`` in well under a second.
"""
from __future__ import annotations

import random
from typing import Callable

import numpy as np

from ..closed_loop import SERIES, ExperimentConfig, SimulationResult, experiment_metrics
from ..control.sliding_mode import SlidingModeController
from ..control.registry import law_class
from ..differentiators import LevantDifferentiator, TrackingFilter, make_differentiator
from ..fuzzy import RULE_VALUES
from ..plant import NonlinearPlant
from ..reference import JoinedReference, trajectory_from_params
from ..sensor import AngleSensor
from .loop import (ABORTED, COLUMNS, FILTER_LEVANT, FILTER_TRACKING, LAW_PID, LAW_SLIDING, NON_FINITE,
                   PID_FIELDS, SM_FIELDS, run_loop)
from .plant import plant_constants
from .reference import reference_array

assert sorted(COLUMNS) == sorted(SERIES), "fast.loop.COLUMNS must name closed_loop.SERIES"


class ErrorLimitExceeded(Exception):
    """|theta_d - x1| went above ``abort_error`` at ``time_s`` (the sample the law did not run)."""

    def __init__(self, time_s: float):
        super().__init__(f"|e| above the abort threshold at t = {time_s:.3f} s")
        self.time_s = time_s


def _law_arrays(config: ExperimentConfig) -> tuple[int, np.ndarray]:
    cls = law_class(config.law)
    p = config.controller_params.validated()
    if issubclass(cls, SlidingModeController):
        flags = {"adaptive": float(cls.adaptive), "fuzzy": float(cls.fuzzy)}
        return LAW_SLIDING, np.array([float(flags[f]) if f in flags else float(getattr(p, f, 0.0))
                                      for f in SM_FIELDS])
    if config.law == "pid":
        return LAW_PID, np.array([float(getattr(p, f)) for f in PID_FIELDS])
    raise ValueError(f"the fast engine has no kernel for law {config.law!r}")


def _filter_arrays(config: ExperimentConfig) -> tuple[int, np.ndarray, float, int]:
    estimator = make_differentiator(config.timing.sample_period, config.filter)
    if isinstance(estimator, TrackingFilter):
        return FILTER_TRACKING, np.array(estimator.gains), 0.0, 0
    if isinstance(estimator, LevantDifferentiator):
        return FILTER_LEVANT, np.array(estimator.gains), estimator.substep, config.filter.levant_substeps
    raise ValueError(f"the fast engine has no kernel for filter {config.filter.method!r}")


def simulate_fast(config: ExperimentConfig, progress: Callable[[float], None] | None = None,
                  abort_error: float | None = None) -> SimulationResult:
    """Run ``config`` on the compiled kernel; agrees with ``simulate(config)`` (see test/core/test_fast_core.py).

    ``progress(1.0)`` is called once at the end.  A non-finite law command raises ValueError as
    ``simulate`` does; ``abort_error`` (rad): :class:`ErrorLimitExceeded` once |theta_d - x1|
    exceeds it (the check report.comparison's watchdog controller makes).
    """
    if config.plant_model != "nonlinear":
        raise ValueError(f"the fast engine runs the nonlinear plant only (got plant_model={config.plant_model!r})")
    law, q = _law_arrays(config)
    method, gains, levant_h, levant_substeps = _filter_arrays(config)
    T, n = config.timing.sample_period, config.samples
    plant = NonlinearPlant(config.plant, config.timing)
    s0 = plant.state()
    x0 = np.array([s0.angle, s0.velocity, s0.pressure_1, s0.pressure_2, 0.0, 0.0])  # at rest: spool at 0
    sensor = AngleSensor(config.sensor)
    sp = sensor.params
    if sp.noise_std > 0.0:      # AngleSensor.read's calls, in its order
        rng = random.Random(sp.seed)
        noise = np.array([rng.gauss(0.0, sp.noise_std) for _ in range(n)])
    else:
        noise = np.zeros(n)
    reference = reference_array(trajectory_from_params(config.reference), T, n)
    # simulate's join at the first estimate (the filter's first update), the blend sampled here
    joined = JoinedReference.from_params(config.reference)
    first = make_differentiator(T, config.filter).update(AngleSensor(config.sensor).read(s0.angle))
    if joined.join(0.0, first.angle):
        k = 0
        while joined.blending and k < n:
            r = joined.sample(k * T)
            reference[k] = (r.angle, r.velocity, r.acceleration, r.jerk)
            k += 1
    out = np.empty((n, len(COLUMNS)))
    status, k = run_loop(plant_constants(config.plant), T, config.plant.substeps, config.timing.computation_delay,
                      config.plant.valve_limit, x0, noise, sp.range_min, sensor.resolution, 2 ** sp.adc_bits - 1,
                      method, gains, levant_h, levant_substeps, reference, law, q, np.array(RULE_VALUES),
                         np.inf if abort_error is None else float(abort_error), out)
    if status == NON_FINITE:
        raise ValueError(f"valve command must be finite (got nan at sample {k})")
    if status == ABORTED:
        raise ErrorLimitExceeded(k * T)
    series = {name: out[:, COLUMNS.index(name)].copy() for name in SERIES}
    if progress is not None:
        progress(1.0)
    return SimulationResult(config, series, experiment_metrics(config, series))
