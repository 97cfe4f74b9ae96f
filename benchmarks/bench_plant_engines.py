"""Plant step alone, three engines: the scalar reference, a Numba kernel, a numpy batch of N runs.

Also ``CompiledPlant.step`` (core/fast/stepper.py): the scalar plant's interface on the Numba
kernel, the ground truth included, as plant_sim steps it.

The numpy batch steps N plants together as arrays (fixed ``substeps`` RK4 sub-steps: the
reference's stiffness re-stepping, which differs per run, is left out, so the batch figure is
a lower bound of its cost).  CPU time (time.process_time) per sample and per run-sample.

    ./tools/env.sh python benchmarks/bench_plant_engines.py [--samples 2000]
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import argparse
import time

import numpy as np

from circhyd_ros.core.fast.plant import (AR1, AR2, BETA, BTR2, CE, CI, D2, INV_J, KV, MGL, ORIFICE, PS, PT,
                                         TAU_0, V10, V20, plant_constants, plant_step)
from circhyd_ros.core.fast.stepper import CompiledPlant
from circhyd_ros.core.params import PlantParameters, TimingParameters
from circhyd_ros.core.plant import NonlinearPlant


def _commands(samples: int) -> np.ndarray:
    """About the AFSMC command on the paper's sine (phi_2 times 20 deg * pi/2 rad/s)."""
    return 0.2 * np.sin(0.5 * np.pi * 1.0e-3 * np.arange(samples))


def scalar(samples: int, cls: type[NonlinearPlant] = NonlinearPlant) -> float:
    """CPU seconds of ``samples`` calls of ``cls().step`` (after one untimed call)."""
    plant = cls()
    plant.step(0.0)
    plant.reset()
    u = _commands(samples)
    t0 = time.process_time()
    for k in range(samples):
        plant.step(u[k])
    return time.process_time() - t0


def numba_kernel(samples: int) -> float:
    p, timing = PlantParameters(), TimingParameters()
    c = plant_constants(p)
    s = NonlinearPlant(p, timing).state()
    x = np.array([s.angle, s.velocity, s.pressure_1, s.pressure_2, 0.0, 0.0])
    plant_step(c, x.copy(), 0.0, 0.0, 0.0, timing.sample_period, p.substeps, timing.computation_delay)
    u = _commands(samples)
    t, prev = 0.0, 0.0
    t0 = time.process_time()
    for k in range(samples):
        t = plant_step(c, x, t, prev, u[k], timing.sample_period, p.substeps, timing.computation_delay)
        prev = u[k]
    return time.process_time() - t0


def _batch_derivatives(c, theta, omega, p1, p2, xv, t):
    """The plant's (1), (5), (7) on arrays (gravity and constant torque only: the default plant)."""
    ps, pt = c[PS], c[PT]
    p1, p2 = np.clip(p1, pt, ps), np.clip(p2, pt, ps)
    positive = xv >= 0.0
    dp_a = np.where(positive, ps - p1, p1 - pt)
    dp_b = np.where(positive, p2 - pt, ps - p2)
    k = c[ORIFICE] * xv
    q1 = k * dp_a / np.sqrt(np.sqrt(dp_a * dp_a + c[D2]))
    q2 = k * dp_b / np.sqrt(np.sqrt(dp_b * dp_b + c[D2]))
    q_int = c[CI] * (p1 - p2)
    dp1 = c[BETA] / (c[V10] + c[AR1] * theta) * (q1 - q_int - c[CE] * (p1 - pt) - c[AR1] * omega)
    dp2 = c[BETA] / (c[V20] - c[AR2] * theta) * (-q2 + q_int - c[CE] * (p2 - pt) + c[AR2] * omega)
    dp1 = np.where(((p1 >= ps) & (dp1 > 0.0)) | ((p1 <= pt) & (dp1 < 0.0)), 0.0, dp1)
    dp2 = np.where(((p2 >= ps) & (dp2 > 0.0)) | ((p2 <= pt) & (dp2 < 0.0)), 0.0, dp2)
    torque = c[MGL] * np.sin(theta) + c[TAU_0]
    return omega, (p1 * c[AR1] - p2 * c[AR2] - c[BTR2] * omega - torque) * c[INV_J], dp1, dp2


def numpy_batch(samples: int, runs: int) -> float:
    p, timing = PlantParameters(), TimingParameters()
    c = plant_constants(p)
    s = NonlinearPlant(p, timing).state()
    x = [np.full(runs, v) for v in (s.angle, s.velocity, s.pressure_1, s.pressure_2)]
    u = _commands(samples)
    n, T = p.substeps, timing.sample_period
    h = T / n
    t0 = time.process_time()
    t = 0.0
    for k in range(samples):
        xv = np.full(runs, c[KV] * u[k])
        for _ in range(n):
            ka = _batch_derivatives(c, *x, xv, t)
            kb = _batch_derivatives(c, *(a + 0.5 * h * d for a, d in zip(x, ka)), xv, t + 0.5 * h)
            kc = _batch_derivatives(c, *(a + 0.5 * h * d for a, d in zip(x, kb)), xv, t + 0.5 * h)
            kd = _batch_derivatives(c, *(a + h * d for a, d in zip(x, kc)), xv, t + h)
            x = [a + h / 6.0 * (da + 2.0 * (db + dc) + dd) for a, da, db, dc, dd in zip(x, ka, kb, kc, kd)]
            x[2], x[3] = np.clip(x[2], c[PT], c[PS]), np.clip(x[3], c[PT], c[PS])
            t += h
    return time.process_time() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()
    n = args.samples
    print(f"plant step alone, {n} samples of 1 ms, CPU time per sample (per run-sample for the batch)")
    print(f"  scalar reference           {scalar(n) / n * 1e6:8.2f} us")
    print(f"  numba kernel (1 run)       {numba_kernel(n) / n * 1e6:8.2f} us")
    print(f"  CompiledPlant.step         {scalar(n, CompiledPlant) / n * 1e6:8.2f} us   (plant_sim's: state included)")
    for runs in (1, 16, 256):
        print(f"  numpy batch of {runs:3d} runs    {numpy_batch(n, runs) / (n * runs) * 1e6:8.2f} us")


if __name__ == "__main__":
    main()
