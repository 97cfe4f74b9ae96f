"""The plant model's numbers: phi of (9) from Table 2, and the reduced model (9) against (1)-(8).

    ./tools/env.sh python benchmarks/model_report.py

Prints phi_1..3 against Table 3, the curvature radius that Tables 2 and 3 imply, and the
open-loop velocity after small valve steps in both directions for both models.
"""
from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # measure this checkout

import dataclasses
import math

from circhyd_ros.core.params import PlantParameters
from circhyd_ros.core.plant import NonlinearPlant, ReducedPlant, generalized_parameters

TABLE_3 = (1.1e-6, 0.37, 9.6e-3)


def steady_velocity(plant, command: float, seconds: float = 0.3) -> float:
    """Mean velocity over the last 0.1 s of a 0.3 s open-loop step from rest (before the end stops)."""
    plant.reset()
    n = int(seconds / 1e-3)
    velocities = []
    for k in range(n):
        plant.step(command)
        if k >= n - 100:
            velocities.append(plant.state().velocity if isinstance(plant, NonlinearPlant) else plant.states[1])
    return sum(velocities) / len(velocities)


def main() -> None:
    p = PlantParameters()
    phi = generalized_parameters(p)
    print(f"R = {p.curvature_radius * 1e3:.1f} mm, eps = A2/A1 = {p.area_ratio:.3f}, "
          f"C_d w = {p.discharge_area_gradient:.4e} m")
    for i, (value, table) in enumerate(zip((phi.phi_1, phi.phi_2, phi.phi_3), TABLE_3), start=1):
        print(f"phi_{i} = {value:.4e}   Table 3: {table:.2e}   ratio {value / table:.3f}")
    # phi_1 ~ 1/R and phi_2 ~ R: the radius each Table 3 value implies.
    r1 = p.curvature_radius * phi.phi_1 / TABLE_3[0]
    r2 = p.curvature_radius * TABLE_3[1] / phi.phi_2
    print(f"R implied by Table 3: phi_1 -> {r1 * 1e3:.1f} mm, phi_2 -> {r2 * 1e3:.1f} mm")
    w_h = math.sqrt(phi.phi_2 / phi.phi_1)
    print(f"hydraulic natural frequency sqrt(phi_2/phi_1) = {w_h:.0f} rad/s ({w_h / 2 / math.pi:.0f} Hz), "
          f"damping phi_3/(2 sqrt(phi_1 phi_2)) = {phi.phi_3 / (2 * math.sqrt(phi.phi_1 * phi.phi_2)):.2f}")
    for payload in (0.0, 10.0):
        q = dataclasses.replace(p, payload_mass_kg=payload)
        g = generalized_parameters(q)
        print(f"payload {payload:g} kg: phi_1 = {g.phi_1:.3e}, phi_3 = {g.phi_3:.3e}")
    print("\nopen-loop velocity 0.2-0.3 s after a valve step from rest, no load (rad/s):")
    print(f"{'u (V)':>8} {'nonlinear':>10} {'reduced':>10} {'ratio':>7}")
    nonlinear, reduced = NonlinearPlant(p), ReducedPlant(p)
    for u in (0.05, -0.05, 0.2, -0.2, 1.0, -1.0):
        vn, vr = steady_velocity(nonlinear, u), steady_velocity(reduced, u)
        print(f"{u:8.2f} {vn:10.4f} {vr:10.4f} {vn / vr:7.3f}")


if __name__ == "__main__":
    main()
