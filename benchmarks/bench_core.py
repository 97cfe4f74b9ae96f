"""Speed of the pure core: plant, filter, controllers per step, and a whole closed-loop run.

    ./tools/env.sh python benchmarks/bench_core.py [--duration 40]

Prints figures; asserts nothing (targets: plant <= 100 us per 1 ms sample, controller <= 10 us
per step, a 40 s closed-loop run < 10 s).
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import argparse
import math
import time

from circhyd_ros.core.closed_loop import ExperimentConfig, simulate
from circhyd_ros.core.control.registry import LAWS, make_controller
from circhyd_ros.core.differentiators import StateEstimate, make_differentiator
from circhyd_ros.core.params import FilterParameters, PlantParameters
from circhyd_ros.core.plant import NonlinearPlant
from circhyd_ros.core.reference import ReferenceSample
from circhyd_ros.core.sensor import AngleSensor


def per_call_us(fn, n: int) -> float:
    """Best of three timings of ``n`` calls, in microseconds per call."""
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - start) / n * 1e6)
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=40.0)
    args = parser.parse_args()

    rows = []
    for label, params in (("plant, nonlinear (5 RK4 sub-steps)", PlantParameters()),
                          ("plant, nonlinear + servo valve + friction",
                           PlantParameters(servo_valve_dynamics=True, coulomb_friction=1.0, static_friction=1.5))):
        plant = NonlinearPlant(params)

        def run_plant(n, plant=plant):
            for k in range(n):
                plant.step(0.2 * math.sin(k * 1e-3))
        rows.append((label, per_call_us(run_plant, 2000), 100.0))

    sensor = AngleSensor()
    rows.append(("sensor read", per_call_us(lambda n: [sensor.read(0.1) for _ in range(n)], 20000), None))
    for method in ("tracking", "levant"):
        est = make_differentiator(1e-3, FilterParameters(method=method))
        rows.append((f"filter, {method}", per_call_us(
            lambda n, est=est: [est.update(0.1 * math.sin(k * 1e-3)) for k in range(n)], 20000), None))
    estimate = StateEstimate(0.1, 0.2, -0.3)
    reference = ReferenceSample(0.11, 0.25, -0.2, 1.0)
    for law in LAWS:
        ctrl = make_controller(law)
        rows.append((f"controller {law}", per_call_us(
            lambda n, ctrl=ctrl: [ctrl.update(estimate, reference) for _ in range(n)], 20000), 10.0))

    print(f"{'component':<44} {'us/call':>9} {'target':>8}")
    for label, us, target in rows:
        tgt = f"<= {target:g}" if target else ""
        print(f"{label:<44} {us:9.2f} {tgt:>8}")

    config = ExperimentConfig(duration=args.duration)
    start = time.perf_counter()
    simulate(config)
    wall = time.perf_counter() - start
    print(f"\nclosed loop, afsmc, {args.duration:g} s simulated: {wall:.2f} s wall "
          f"({args.duration / wall:.1f}x real time; target < 10 s for 40 s)")


if __name__ == "__main__":
    main()
