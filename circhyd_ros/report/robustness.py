"""The robustness campaign: every law over a scenario matrix of the hip joint's operating range.

A :class:`Scenario` is small frozen data (picklable, JSON-able) that names one closed-loop run;
:func:`run_scenario` simulates it (through :func:`~circhyd_ros.report.comparison.simulate_guarded`)
and returns a flat row; :func:`run_campaign` runs many on one executor
(:mod:`circhyd_ros.report.executor`), caching each row in ``OUTPUT/cache/<key>.json`` so that an
interrupted campaign resumes.  :func:`write_campaign` writes robustness.md, robustness.csv and
robustness_heatmap.png.  The matrix, the flags and the goals are described in docs/robustness.md.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..core.control.registry import LAWS
from .formatting import csv_text, json_safe

#: Reference trajectories of the matrix: ReferenceParameters changes by name.
TRAJECTORIES: dict[str, dict[str, Any]] = {
    "paper_sine": {"kind": "sine"},
    "sine_30deg_0.5hz": {"kind": "sine", "amplitude_deg": 30.0, "frequency_hz": 0.5},
    "gait_1.0s": {"kind": "gait", "gait_period": 1.0, "gait_scale": 1.0},
    "gait_1.0s_x1.2": {"kind": "gait", "gait_period": 1.0, "gait_scale": 1.2},
    "gait_1.6s_x1.2": {"kind": "gait", "gait_period": 1.6, "gait_scale": 1.2},
    "multisine_2.5hz": {"kind": "sines", "sines_amplitudes_deg": (10.0, 5.0, 2.0),
                        "sines_frequencies_hz": (0.3, 1.1, 2.5), "sines_phases": (0.0, 1.0, 2.0)},
    "smooth_step_20deg": {"kind": "step", "step_from_deg": 0.0, "step_to_deg": 20.0, "step_start": 1.0,
                          "step_duration": 0.5},
}
#: Friction (Coulomb + Stribeck) and second-order servo valve, "on" of the matrix.
FRICTION = {"coulomb_friction": 2.0, "static_friction": 3.0}
SERVO_VALVE = {"servo_valve_dynamics": True, "servo_valve_bandwidth_hz": 80.0}
#: External disturbance torque: constant plus 2 Hz sinusoid (N m).
DISTURBANCE = {"disturbance_torque": 2.0, "disturbance_amplitude": 3.0, "disturbance_frequency_hz": 2.0}
#: An estimate counts as resting on a projection bound within this relative distance of it.
BOUND_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run of the campaign: everything as plain values (a Dask worker can run it)."""

    name: str
    law: str
    trajectory: str = "paper_sine"
    duration: float = 40.0
    payload_kg: float = 0.0
    factors: tuple[tuple[str, float], ...] = ()     # plant parameters scaled (perturbed_parameters)
    plant: tuple[tuple[str, Any], ...] = ()         # plant parameters set (friction, servo, disturbance)
    sensor_seed: int = 1
    computation_delay: float | None = None          # s; None: the default
    controller: tuple[tuple[str, Any], ...] = ()    # the law's parameters changed (remedy studies)
    engine: str = "core"                            # comparison.ENGINES; not part of the cache key

    def config(self):
        """The :class:`~circhyd_ros.core.closed_loop.ExperimentConfig` of this run."""
        from ..core.closed_loop import ExperimentConfig, default_controller_parameters
        from ..core.params import PlantParameters, ReferenceParameters, SensorParameters, TimingParameters
        from ..core.plant import perturbed_parameters
        from ..core.reference import trajectory_from_params

        reference = ReferenceParameters().updated(TRAJECTORIES[self.trajectory])
        start = trajectory_from_params(reference).sample(0.0).angle     # a stride begins where the joint is
        plant = perturbed_parameters(PlantParameters(), dict(self.factors))
        plant = plant.updated({"payload_mass_kg": self.payload_kg, "initial_angle": start, **dict(self.plant)})
        timing = TimingParameters()
        if self.computation_delay is not None:
            timing = timing.updated({"computation_delay": self.computation_delay})
        controllers = default_controller_parameters()
        if self.controller:
            controllers[self.law] = controllers[self.law].updated(dict(self.controller))
        return ExperimentConfig(law=self.law, duration=self.duration, plant=plant, timing=timing,
                                sensor=SensorParameters().updated({"seed": self.sensor_seed}),
                                reference=reference,
                                controllers=controllers)

    @property
    def nominal(self) -> bool:
        """The plant, sensor and timing of the defaults, a 40 s run: a scenario of the accuracy goals."""
        return (not self.factors and not self.plant and self.sensor_seed == 1 and self.computation_delay is None
                and self.duration == 40.0 and not self.controller)

    def key(self) -> str:
        """Cache key: a hash of the resolved configuration (the law's own parameters only), so
        changed defaults are re-run."""
        config = self.config()
        config = dataclasses.replace(config, controllers={self.law: config.controller_params})
        text = json.dumps(json_safe(dataclasses.asdict(config)), sort_keys=True, default=str)
        name = self.name.replace("/", "_").replace("\\", "_")     # a file name in the cache
        return f"{name}_{self.law}_{hashlib.sha256(text.encode()).hexdigest()[:12]}"


#: Duration of the runs that vary one thing off the nominal 1 s stride with 10 kg (metrics over 10-20 s).
SWEEP_DURATION = 20.0
#: Duration of the long run on the hardest stride, for drift.
DRIFT_DURATION = 600.0


def _conditions(full: bool, drift_duration: float = DRIFT_DURATION) -> list[dict[str, Any]]:
    """The scenario conditions (without the law): name -> Scenario fields."""
    out: list[dict[str, Any]] = []

    def add(name: str, **fields: Any) -> None:
        out.append({"name": name, **fields})

    payloads = (0.0, 10.0, 20.0) if full else (0.0, 20.0)
    for m in payloads:
        add(f"paper_sine_{m:g}kg", trajectory="paper_sine", payload_kg=m)
    gaits = ("gait_1.0s", "gait_1.0s_x1.2", "gait_1.6s_x1.2") if full else ("gait_1.0s",)
    for traj in gaits:
        for m in ((0.0, 10.0) if full else (10.0,)):
            add(f"{traj}_{m:g}kg", trajectory=traj, payload_kg=m)
    if not full:
        return out
    add("sine_30deg_0.5hz_0kg", trajectory="sine_30deg_0.5hz")
    add("sine_30deg_0.5hz_10kg", trajectory="sine_30deg_0.5hz", payload_kg=10.0)
    add("multisine_2.5hz_0kg", trajectory="multisine_2.5hz")
    add("multisine_2.5hz_10kg", trajectory="multisine_2.5hz", payload_kg=10.0)
    add("smooth_step_20deg_10kg", trajectory="smooth_step_20deg", payload_kg=10.0, duration=20.0)
    from ..core.plant import UNCERTAIN_PARAMETERS
    for name in UNCERTAIN_PARAMETERS:
        for f in (0.7, 1.3):
            add(f"gait_1.0s_10kg_{name}_x{f:g}", trajectory="gait_1.0s", payload_kg=10.0, factors=((name, f),),
                duration=SWEEP_DURATION)
    add("gait_1.0s_10kg_worst_corner", trajectory="gait_1.0s", payload_kg=10.0,
        factors=(("bulk_modulus", 0.7), ("supply_pressure", 0.7), ("inertia", 1.3), ("viscous_damping", 1.3),
                 ("leakage", 1.3)), duration=SWEEP_DURATION)
    add("gait_1.0s_10kg_friction_servo", trajectory="gait_1.0s", payload_kg=10.0,
        plant=tuple({**FRICTION, **SERVO_VALVE}.items()), duration=SWEEP_DURATION)
    add("gait_1.0s_10kg_disturbance", trajectory="gait_1.0s", payload_kg=10.0, plant=tuple(DISTURBANCE.items()),
        duration=SWEEP_DURATION)
    add("paper_sine_20kg_friction_servo_disturbance", payload_kg=20.0,
        plant=tuple({**FRICTION, **SERVO_VALVE, **DISTURBANCE}.items()))
    for seed in (2, 3):
        add(f"gait_1.0s_10kg_seed{seed}", trajectory="gait_1.0s", payload_kg=10.0, sensor_seed=seed,
            duration=SWEEP_DURATION)
    for delay in (0.0, 5.0e-4 - 1.0e-9):
        add(f"gait_1.0s_10kg_delay_{delay * 1e3:.1f}ms", trajectory="gait_1.0s", payload_kg=10.0,
            computation_delay=delay, duration=SWEEP_DURATION)
    add(f"drift_{drift_duration:g}s_gait_1.0s_x1.2_10kg", trajectory="gait_1.0s_x1.2", payload_kg=10.0,
        duration=drift_duration, drift=True)
    return out


def scenario_matrix(full: bool = True, laws: Sequence[str] = LAWS, duration: float | None = None,
                    drift_duration: float = DRIFT_DURATION) -> list[Scenario]:
    """The campaign's scenarios × ``laws``; ``full=False`` is the test subset (a few conditions).

    ``duration`` replaces every run's duration (a shorter smoke test).  The drift run is for the
    adaptive laws only (the others have no estimate to drift).
    """
    unknown = [law for law in laws if law not in LAWS]
    if unknown:
        raise ValueError(f"unknown controller law(s) {', '.join(unknown)}; choose from {', '.join(LAWS)}")
    out = []
    for cond in _conditions(full, drift_duration):
        drift = cond.pop("drift", False)
        if duration is not None:
            cond = {**cond, "duration": float(duration)}
        out.extend(Scenario(law=law, **cond) for law in laws
                   if not drift or getattr(LAWS[law], "adaptive", False))
    return out


#: The paper's adaptation (19), (21) as printed: no remedy, the earlier factor-of-100 bounds.
PAPER_LAW = (("integral_gain", 0.0), ("adaptation_filter_hz", 0.0), ("e_modification", 0.0),
             ("sigma_modification", 0.0), ("adaptation_dead_zone", 0.0), ("desired_compensation", False),
             ("phi_1_min", 1.1e-7), ("phi_1_max", 1.1e-5), ("phi_2_min", 3.7e-2), ("phi_2_max", 3.7),
             ("phi_3_min", 4.8e-5), ("phi_3_max", 9.6e-4), ("phi_2_initial", 0.30))
#: AFSMC variants of the remedy study: name -> changes to the defaults.
REMEDIES: dict[str, tuple[tuple[str, Any], ...]] = {
    "(19), (21) as printed, bounds x100": PAPER_LAW,
    "previous defaults (dead zone 100)": PAPER_LAW[:4] + PAPER_LAW[5:],
    "defaults": (),
    "defaults without the integral term": (("integral_gain", 0.0),),
    "defaults without the adaptation low-pass": (("adaptation_filter_hz", 0.0),),
    "defaults without e-modification": (("e_modification", 0.0),),
    "defaults without the dead zone": (("adaptation_dead_zone", 0.0),),
    "defaults + sigma-modification 0.05/s": (("sigma_modification", 0.05),),
    "defaults + desired compensation": (("desired_compensation", True),),
}
REMEDY_CONDITIONS = ("gait_1.0s_0kg", "gait_1.0s_10kg", "paper_sine_20kg")


def remedy_matrix(duration: float | None = None) -> list[Scenario]:
    """AFSMC with each remedy of :data:`REMEDIES` on :data:`REMEDY_CONDITIONS` (named 'remedy: condition')."""
    conditions = {c["name"]: c for c in _conditions(True) if not c.get("drift")}
    out = []
    for remedy, changes in REMEDIES.items():
        for name in REMEDY_CONDITIONS:
            cond = {**conditions[name], "name": f"{remedy}: {name}"}
            if duration is not None:
                cond["duration"] = float(duration)
            out.append(Scenario(law="afsmc", controller=changes, **cond))
    return out


def remedy_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """Remedy -> max |e| per condition, worst case, phi_hat drift and time on a bound."""
    lines = ["| AFSMC variant | " + " | ".join(REMEDY_CONDITIONS) + " | worst max abs e | phi_hat drift "
             "(2nd half) | on a bound (s) |", "|---|" + "---|" * (len(REMEDY_CONDITIONS) + 3)]
    for remedy in REMEDIES:
        mine = [r for r in rows if r["scenario"].startswith(remedy + ":")]
        if not mine:
            continue
        errs = [r.get("max_abs_error_deg") for r in mine]
        finite = [e for e in errs if isinstance(e, float) and math.isfinite(e)]
        cells = [_text(e) + ("" if r.get("status") == "ok" else f" {r.get('status')}") for e, r in zip(errs, mine)]
        lines.append(f"| {remedy} | " + " | ".join(cells) + f" | {_text(max(finite) if finite else None)} | "
                     f"{_text(max((r.get('phi_drift_second_half') or 0.0) for r in mine))} | "
                     f"{_text(max((r.get('at_bound_longest_s') or 0.0) for r in mine))} |")
    return "\n".join(lines) + "\n"


def _longest_run(mask: np.ndarray) -> int:
    """Length of the longest run of True in ``mask``."""
    if not mask.any():
        return 0
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return int((ends - starts).max())


def estimate_flags(series: dict[str, np.ndarray], params, sample_period: float) -> dict[str, float]:
    """How long phi_hat rests on a projection bound (21), and how much it drifts over the second half."""
    longest, total, drift = 0.0, 0.0, 0.0
    for i in (1, 2, 3):
        phi = np.asarray(series[f"phi_hat_{i}"], dtype=float)
        lo, hi = getattr(params, f"phi_{i}_min"), getattr(params, f"phi_{i}_max")
        tol = BOUND_TOLERANCE * max(abs(hi), abs(lo), 1e-30)
        at = (phi <= lo + tol) | (phi >= hi - tol)
        longest = max(longest, _longest_run(at) * sample_period)
        total = max(total, float(np.count_nonzero(at)) * sample_period)
        half = phi[phi.size // 2]
        if half != 0.0:
            drift = max(drift, abs(float(phi[-1]) - half) / abs(half))
    return {"at_bound_longest_s": longest, "at_bound_total_s": total, "phi_drift_second_half": drift}


def run_scenario(scenario: Scenario) -> dict[str, Any]:
    """Simulate ``scenario``; a flat row of figures and flags (never raises: status 'failed')."""
    from .comparison import simulate_guarded

    started = time.perf_counter()
    row: dict[str, Any] = {"scenario": scenario.name, "law": scenario.law, "trajectory": scenario.trajectory,
                           "payload_kg": scenario.payload_kg, "duration_s": scenario.duration,
                           "nominal": scenario.nominal}
    try:
        config = scenario.config()
        result, status, note, stopped = simulate_guarded(config, engine=scenario.engine)
        m = result.metrics
        angle = np.asarray(result["angle"], dtype=float)
        p = config.plant
        margin = math.radians(1.0)
        row.update({
            "status": status, "note": note, "stopped_at_s": stopped,
            "max_abs_error_deg": m["max_abs_error_deg"], "rms_error_deg": m["rms_error_deg"],
            "saturation_percent": 100.0 * m["saturation_fraction"], "max_abs_u_v": m["max_abs_u_v"],
            "chattering_v_per_step": m["chattering_v_per_step"],
            "end_stop": bool(np.any(angle >= p.end_stop_max - margin) or np.any(angle <= p.end_stop_min + margin)),
        })
        if hasattr(config.controller_params, "phi_1_min"):
            row.update(estimate_flags(result.series, config.controller_params, config.timing.sample_period))
            row["phi_error_final"] = max(m["phi_hat_relative_error_final"])
        if scenario.duration >= 120.0:
            t, e = np.asarray(result["time"]), np.abs(np.asarray(result["error"])) * 180.0 / math.pi
            late = t >= t[-1] - 20.0
            early = (t >= 20.0) & (t < 40.0)
            row["max_abs_error_first_deg"] = float(e[early].max())
            row["max_abs_error_last_deg"] = float(e[late].max())
    except Exception as exc:  # noqa: BLE001 - a failed run is a row, the campaign goes on
        row.update({"status": "failed", "note": f"{type(exc).__name__}: {exc}"})
    row["wall_time_s"] = round(time.perf_counter() - started, 2)
    return row


CSV_COLUMNS = ("scenario", "law", "trajectory", "payload_kg", "duration_s", "nominal", "status", "max_abs_error_deg",
               "rms_error_deg", "saturation_percent", "max_abs_u_v", "chattering_v_per_step", "end_stop",
               "at_bound_longest_s", "at_bound_total_s", "phi_drift_second_half", "phi_error_final",
               "max_abs_error_first_deg", "max_abs_error_last_deg", "stopped_at_s", "note", "wall_time_s")


def run_campaign(scenarios: Sequence[Scenario], output_dir: str | Path, *, executor=None, jobs: int | None = None,
                 progress: Callable[[str], None] | None = print, run_missing: bool = True) -> list[dict[str, Any]]:
    """Rows of ``scenarios`` in order; each cached in ``output_dir``/cache, cached ones not re-run.

    ``run_missing=False``: the cached rows only, the others with status 'not run'.
    """
    from .executor import run_all

    cache = Path(output_dir) / "cache"
    cache.mkdir(parents=True, exist_ok=True)
    keys = [s.key() for s in scenarios]
    rows: list[dict[str, Any] | None] = [None] * len(scenarios)
    todo = []
    for i, key in enumerate(keys):
        path = cache / f"{key}.json"
        if path.is_file():
            try:
                rows[i] = json.loads(path.read_text())
                continue
            except ValueError:
                pass                       # a half-written file of an interrupted run: run it again
        todo.append(i)
    todo.sort(key=lambda i: -scenarios[i].duration)     # longest first: the pool's tail stays short
    if not run_missing:
        for i in todo:
            rows[i] = {"scenario": scenarios[i].name, "law": scenarios[i].law, "status": "not run",
                       "trajectory": scenarios[i].trajectory, "payload_kg": scenarios[i].payload_kg}
        todo = []
    if progress is not None:
        progress(f"robustness: {len(scenarios)} runs, {len(scenarios) - len(todo)} cached, {len(todo)} to run")
    started = time.perf_counter()
    done = 0

    def finished(j: int, row: dict[str, Any]) -> None:
        nonlocal done
        done += 1
        i = todo[j]
        rows[i] = row
        tmp = cache / f"{keys[i]}.json.tmp"
        tmp.write_text(json.dumps(json_safe(row), sort_keys=True))
        tmp.replace(cache / f"{keys[i]}.json")
        if progress is not None:
            elapsed = time.perf_counter() - started
            err = row.get("max_abs_error_deg")
            what = f"max|e| {err:.3g} deg" if isinstance(err, float) else "max|e| n/a"
            progress(f"[{done:>{len(str(len(todo)))}}/{len(todo)}] {row['scenario']} {row['law']:<5} "
                     f"{row['status']:<8} {what}  ({row['wall_time_s']:.1f} s)  elapsed {elapsed:.0f} s, "
                     f"ETA {elapsed / done * (len(todo) - done):.0f} s")

    def failed(j: int, exc: BaseException) -> dict[str, Any]:
        s = scenarios[todo[j]]
        return {"scenario": s.name, "law": s.law, "status": "failed", "wall_time_s": 0.0,
                "note": f"worker failed: {type(exc).__name__}: {exc}"}

    run_all(run_scenario, [scenarios[i] for i in todo], executor=executor, jobs=jobs,
            on_done=finished, on_error=failed)
    return rows  # type: ignore[return-value]


# ---------------------------------------------------------------------------------------------
# Goals (issue 14) and output files

#: max |e| goals (deg): (trajectory prefix, largest payload) -> bound for AFSMC.
ERROR_GOALS = (("paper_sine", 20.0, 0.2), ("gait_1.0s", 10.0, 0.3), ("gait_1.6s", 10.0, 0.3))
#: AFSMC within this factor of the best other law in every scenario.
BEST_FACTOR = 1.10
#: Longest time an estimate may rest on a projection bound.
AT_BOUND_LIMIT_S = 1.0


def error_goal_deg(row: dict[str, Any]) -> float | None:
    """The absolute max |e| goal of :data:`ERROR_GOALS` (deg) for a run's row, None where none applies."""
    if not row.get("nominal"):
        return None
    bounds = [bound for prefix, payload, bound in ERROR_GOALS
              if row.get("trajectory", "").startswith(prefix) and row.get("payload_kg", 0.0) <= payload]
    return min(bounds) if bounds else None


def goal_bound_deg(row: dict[str, Any], others: Sequence[dict[str, Any]]) -> float | None:
    """The largest max |e| (deg) that meets every accuracy goal of :func:`goal_failures` in the
    scenario of ``row``, given the other laws' rows of that scenario: the absolute goal,
    :data:`BEST_FACTOR` x the best other law, and SMC's figure with payload (AFSMC must be ahead)."""
    bounds = [b for b in (error_goal_deg(row),) if b is not None]
    errs = {o["law"]: o.get("max_abs_error_deg") for o in others}
    finite = [e for e in errs.values() if isinstance(e, float) and math.isfinite(e)]
    if finite:
        bounds.append(BEST_FACTOR * min(finite))
    smc = errs.get("smc")
    if row.get("payload_kg", 0.0) > 0.0 and isinstance(smc, float) and math.isfinite(smc):
        bounds.append(smc)
    return min(bounds) if bounds else None


def goal_failures(rows: Sequence[dict[str, Any]], law: str = "afsmc") -> list[str]:
    """The goals of issue 14 that ``rows`` miss, one line each (empty: all met)."""
    by = {(r["scenario"], r["law"]): r for r in rows}
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    out = []
    for name in scenarios:
        r = by.get((name, law))
        if r is None:
            continue
        err = r.get("max_abs_error_deg")
        if r.get("status") != "ok" or r.get("end_stop") or (r.get("saturation_percent") or 0.0) > 0.0:
            out.append(f"{name}: {law} {r.get('status')}, end stop {r.get('end_stop')}, "
                       f"saturated {r.get('saturation_percent')} %")
        bound = error_goal_deg(r)
        if bound is not None and isinstance(err, float) and err >= bound:
            out.append(f"{name}: {law} max |e| {err:.3f} deg >= {bound} deg")
        others = [by[(name, o)].get("max_abs_error_deg") for o in LAWS if o != law and (name, o) in by]
        others = [e for e in others if isinstance(e, float) and math.isfinite(e)]
        if others and isinstance(err, float) and err > BEST_FACTOR * min(others):
            out.append(f"{name}: {law} max |e| {err:.3f} deg > {BEST_FACTOR:g} x best other {min(others):.3f} deg")
        if (r.get("at_bound_longest_s") or 0.0) > AT_BOUND_LIMIT_S:
            out.append(f"{name}: an estimate rests on a projection bound for {r['at_bound_longest_s']:.1f} s")
        smc = by.get((name, "smc"), {}).get("max_abs_error_deg")
        if r.get("payload_kg", 0.0) > 0.0 and isinstance(smc, float) and isinstance(err, float) and err >= smc:
            out.append(f"{name}: {law} max |e| {err:.3f} deg not ahead of SMC's {smc:.3f} deg with payload")
    for name in scenarios:
        for other in LAWS:
            r = by.get((name, other))
            if other != law and r is not None and (r.get("status") != "ok" or r.get("end_stop")):
                out.append(f"{name}: {other} {r.get('status')}{', at an end stop' if r.get('end_stop') else ''}")
    return out


def campaign_markdown(rows: Sequence[dict[str, Any]], command: str) -> str:
    """The table of max |e| per scenario (rows) and law (columns), flags beside, and the goals."""
    laws = [law for law in LAWS if any(r["law"] == law for r in rows)]
    by = {(r["scenario"], r["law"]): r for r in rows}
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    lines = ["# Robustness campaign", "", f"Produced by `{command}`.", "",
             "max |e| (deg) over t >= 20 s (the second half of shorter runs), true joint angle. Flags: "
             "S saturated valve, E end stop (within 1 deg), U unstable (stopped), D diverged, F failed, "
             f"B an estimate on a projection bound longer than {AT_BOUND_LIMIT_S:g} s (longest given).", "",
             "| scenario | " + " | ".join(law.upper() for law in laws) + " | best |",
             "|---|" + "---|" * (len(laws) + 1)]
    for name in scenarios:
        cells, errs = [], {}
        for law in laws:
            r = by.get((name, law), {})
            err = r.get("max_abs_error_deg")
            flags = ""
            if (r.get("saturation_percent") or 0.0) > 0.0:
                flags += "S"
            if r.get("end_stop"):
                flags += "E"
            flags += {"unstable": "U", "diverged": "D", "failed": "F"}.get(r.get("status", ""), "")
            if (r.get("at_bound_longest_s") or 0.0) > AT_BOUND_LIMIT_S:
                flags += f"B{r['at_bound_longest_s']:.0f}s"
            if isinstance(err, float) and math.isfinite(err):
                errs[law] = err
            cells.append(("" if err is None else f"{err:.3f}") + (f" {flags}" if flags else ""))
        best = min(errs, key=errs.get).upper() if errs else ""
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {best} |")
    drift = [r for r in rows if r.get("max_abs_error_last_deg") is not None]
    if drift:
        lines += ["", "Long runs (drift): max |e| over 20-40 s and over the last 20 s, relative change of phi_hat "
                  "over the second half, longest time on a projection bound.", "",
                  "| scenario | law | max abs e 20-40 s | max abs e last 20 s | phi_hat drift | on bound (s) |",
                  "|---|---|---|---|---|---|"]
        for r in drift:
            lines.append(f"| {r['scenario']} | {r['law'].upper()} | {r['max_abs_error_first_deg']:.3f} | "
                         f"{r['max_abs_error_last_deg']:.3f} | {_text(r.get('phi_drift_second_half'))} | "
                         f"{_text(r.get('at_bound_longest_s'))} |")
    failures = goal_failures(rows)
    lines += ["", "## Goals (issue 14)", ""]
    lines += [f"- MISSED: {f}" for f in failures] if failures else ["- all met"]
    return "\n".join(lines) + "\n"


def _text(v: Any) -> str:
    return "" if v is None else (f"{v:.3g}" if isinstance(v, float) else str(v))


def heatmap_figure(rows: Sequence[dict[str, Any]]):
    """max |e| per scenario × law as a colour map (log scale), flags written in the cells."""
    from matplotlib.colors import LogNorm

    from .plots import _new_figure

    laws = [law for law in LAWS if any(r["law"] == law for r in rows)]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    by = {(r["scenario"], r["law"]): r for r in rows}
    grid = np.full((len(scenarios), len(laws)), np.nan)
    for i, name in enumerate(scenarios):
        for j, law in enumerate(laws):
            err = by.get((name, law), {}).get("max_abs_error_deg")
            if isinstance(err, float) and math.isfinite(err):
                grid[i, j] = max(err, 1e-3)
    fig = _new_figure((2.0 + 1.3 * len(laws), 1.2 + 0.28 * len(scenarios)), 100)
    ax = fig.subplots()
    finite = grid[np.isfinite(grid)]
    norm = LogNorm(vmin=max(0.02, float(finite.min())) if finite.size else 0.02,
                   vmax=max(1.0, float(finite.max())) if finite.size else 1.0)
    image = ax.imshow(grid, aspect="auto", cmap="viridis", norm=norm)
    for i, name in enumerate(scenarios):
        for j, law in enumerate(laws):
            r = by.get((name, law), {})
            flag = ("S" if (r.get("saturation_percent") or 0.0) > 0 else "") + ("E" if r.get("end_stop") else "") \
                + ("B" if (r.get("at_bound_longest_s") or 0.0) > AT_BOUND_LIMIT_S else "")
            text = "n/a" if not np.isfinite(grid[i, j]) else f"{grid[i, j]:.2f}{' ' + flag if flag else ''}"
            ax.text(j, i, text, ha="center", va="center", fontsize=6, color="white")
    ax.set_xticks(range(len(laws)), [law.upper() for law in laws])
    ax.set_yticks(range(len(scenarios)), scenarios, fontsize=6)
    fig.colorbar(image, ax=ax, label="max |e| (deg)")
    ax.set_title("max |e| per law and scenario (S saturated, E end stop, B on a bound > 1 s)", fontsize="small")
    return fig


def write_campaign(rows: Sequence[dict[str, Any]], output_dir: str | Path, command: str) -> list[Path]:
    """robustness.md, robustness.csv and robustness_heatmap.png in ``output_dir``."""
    from .plots import save_png

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, csv_path = out / "robustness.md", out / "robustness.csv"
    md.write_text(campaign_markdown(rows, command))
    csv_path.write_text(csv_text(({k: r.get(k) for k in CSV_COLUMNS} for r in rows), CSV_COLUMNS))
    return [md, csv_path, save_png(heatmap_figure(rows), out / "robustness_heatmap.png")]
