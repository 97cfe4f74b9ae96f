"""Composite adaptation (the identification mode, config/identification.yaml) measured.

    ./tools/env.sh python benchmarks/identification.py [--jobs N] [--output DIR]

Prints the markdown tables of docs/robustness.md, "Identification: composite adaptation":
|phi_hat - phi| / phi at 20 s on the reduced model (9) and on the nonlinear plant (1)-(8),
with AFSMC's defaults and in the identification mode (and with its projection bounds opened,
to show where phi_hat goes on the nonlinear plant), then AFSMC's robustness matrix (fast
engine, runs cached in DIR/cache) with the defaults and in the identification mode.
"""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # measure this checkout

import argparse
import dataclasses
import math

import numpy as np

from circhyd_ros.core.closed_loop import simulate
from circhyd_ros.core.config_files import load_groups
from circhyd_ros.core.control.registry import parameter_groups
from circhyd_ros.core.fast.simulate import simulate_fast
from circhyd_ros.report.robustness import Scenario, run_campaign, scenario_matrix

IDENTIFICATION_FILE = ROOT / "config" / "identification.yaml"
#: Projection bounds opened 100-fold: where phi_hat goes when (21) does not hold it.
OPEN_BOUNDS = {"phi_1_min": 5.3e-9, "phi_1_max": 2.9e-3, "phi_2_min": 3.2e-3, "phi_2_max": 46.0,
               "phi_3_min": 2.9e-6, "phi_3_max": 0.78}
CONDITIONS = (("multisine_2.5hz", 0.0), ("multisine_2.5hz", 10.0), ("gait_1.0s", 0.0), ("gait_1.0s", 10.0),
              ("paper_sine", 0.0), ("paper_sine", 10.0))


def identification_changes() -> dict:
    """The identification mode: AFSMC's parameters that config/identification.yaml changes."""
    params = load_groups([IDENTIFICATION_FILE], "controller", parameter_groups())["afsmc"]
    defaults = type(params)()
    return {f.name: getattr(params, f.name) for f in dataclasses.fields(params)
            if getattr(params, f.name) != getattr(defaults, f.name)}


def estimate_row(trajectory: str, payload_kg: float, changes: dict, model: str) -> str:
    """One row: relative phi_hat errors at 20 s and max |e| over 10-20 s."""
    scenario = Scenario(name="id", law="afsmc", trajectory=trajectory, payload_kg=payload_kg, duration=20.0,
                        controller=tuple(changes.items()))
    config = scenario.config()
    if model == "reduced":
        result = simulate(dataclasses.replace(config, plant_model="reduced"))
    else:
        result = simulate_fast(config)
    m = result.metrics
    rel = [(h - v) / v for h, v in zip(m["phi_hat_final"], m["phi_true"])]
    late = result["time"] >= 10.0
    error = math.degrees(float(np.max(np.abs(result["reference"] - result["angle"])[late])))
    return (f"| {trajectory} | {payload_kg:g} | " + " | ".join(f"{100 * r:+.0f} %" for r in rel)
            + f" | {error:.3f} |")


def estimate_tables(identification: dict) -> None:
    head = "| trajectory | payload (kg) | phi_hat_1 | phi_hat_2 | phi_hat_3 | max abs e, 10-20 s (deg) |\n" \
           "|---|---|---|---|---|---|"
    for model, label in (("reduced", "the model (9)"), ("nonlinear", "the nonlinear plant (1)-(8)")):
        variants = [("AFSMC defaults", {}), ("identification mode", identification)]
        if model == "nonlinear":
            variants.append(("identification mode, bounds opened 100-fold", {**identification, **OPEN_BOUNDS}))
        for name, changes in variants:
            print(f"\n(phi_hat - phi) / phi at 20 s on {label}, {name}:\n\n{head}")
            for trajectory, payload in CONDITIONS:
                print(estimate_row(trajectory, payload, changes, model))


def matrix_table(identification: dict, output: Path, jobs: int) -> None:
    base = [dataclasses.replace(s, engine="fast") for s in scenario_matrix(full=True, laws=("afsmc",))]
    scenarios = base + [dataclasses.replace(s, controller=tuple(identification.items())) for s in base]
    rows = run_campaign(scenarios, output, jobs=jobs, progress=lambda text: print(text, file=sys.stderr))
    defaults, ident = rows[:len(base)], rows[len(base):]

    def cell(row: dict, key: str, digits: int = 3) -> str:
        value = row.get(key)
        text = "-" if value is None else f"{value:.{digits}f}"
        return text if row.get("status") == "ok" else f"{text} {row.get('status')}"

    print("\nAFSMC over the robustness matrix (fast engine), defaults / identification mode:\n")
    print("| scenario | max abs e (deg) | max abs e, identification | worst phi error | worst phi error, "
          "identification | longest on a bound (s) | same, identification |\n|---|---|---|---|---|---|---|")
    for a, b in zip(defaults, ident):
        print(f"| {a['scenario']} | {cell(a, 'max_abs_error_deg')} | {cell(b, 'max_abs_error_deg')} | "
              f"{cell(a, 'phi_error_final', 2)} | {cell(b, 'phi_error_final', 2)} | "
              f"{cell(a, 'at_bound_longest_s', 1)} | {cell(b, 'at_bound_longest_s', 1)} |")
    worse = sum(1 for a, b in zip(defaults, ident)
                if (b.get("max_abs_error_deg") or math.inf) > 1.1 * (a.get("max_abs_error_deg") or 0.0))
    print(f"\nidentification mode more than 10 % less accurate in {worse} of {len(base)} scenarios")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2, help="parallel processes for the matrix")
    parser.add_argument("--output", type=Path, default=Path("runs/identification"),
                        help="directory of the matrix's cached runs")
    args = parser.parse_args(argv)
    identification = identification_changes()
    print(f"identification mode (config/identification.yaml): {identification}")
    estimate_tables(identification)
    matrix_table(identification, args.output, args.jobs)
    return 0


if __name__ == "__main__":
    sys.exit(main())
