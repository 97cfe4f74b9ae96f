"""Gain search for one control law with Optuna (issue 16): search space, objective, outputs.

A trial runs the law with its sampled gains on a scenario set of the robustness campaign
(:func:`~circhyd_ros.report.robustness.run_campaign`: the executor and the per-run cache) and
scores :func:`objective`, the worst :func:`scenario_cost` over the set (deg; lower is better).
:func:`run_study` keeps the study in an Optuna RDB storage (SQLite by default), so re-running
continues it; :func:`write_study` writes the best gains as a ROS parameter file, the trial table
and the plots.  The objective, the search space and the storage are described in docs/tuning.md.
"""
from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..core.control.registry import parameter_groups
from .formatting import csv_text
from .robustness import Scenario, goal_bound_deg, run_campaign, scenario_matrix

#: Per law, the gains searched: a factor F (log-uniform over default/F .. default*F) or, for a
#: gain whose default is 0, an explicit (low, high); either is clipped to the spec's bounds.
SEARCH_SPACE: dict[str, dict[str, float | tuple[float, float]]] = {
    "afsmc": {"c1": 10.0, "c2": 10.0, "gain_min": 10.0, "gain_max": 10.0, "gamma_2": 100.0,
              "boundary_layer": 10.0, "gamma_1": 100.0, "gamma_3": 100.0,
              # the robust-adaptive remedies of docs/robustness.md and phi_2(0) within its projection bounds
              "integral_gain": 10.0, "adaptation_filter_hz": 3.0, "e_modification": 10.0,
              "adaptation_dead_zone": 10.0, "phi_2_initial": (0.32, 0.46)},
    "asmc": {"c1": 10.0, "c2": 10.0, "proportional_gain": 10.0, "gamma_2": 100.0, "boundary_layer": 10.0},
    "smc": {"c1": 10.0, "c2": 10.0, "proportional_gain": 10.0, "boundary_layer": 10.0},
    "pid": {"kp": 10.0, "ki": 10.0, "kd": (1.0e-4, 1.0)},
}
#: Gains that must not decrease along the pair: a trial that samples them the other way round
#: runs them sorted (recorded as the trial's ``gains``).
ORDERED = (("gain_min", "gain_max"),)

#: Cost of a run that went unstable, diverged, failed or reached an end stop (deg).
FAILED_COST_DEG = 90.0
#: Cost per percent of samples with |u| at the valve limit (deg per %).
SATURATION_COST_DEG_PER_PERCENT = 1.0
#: Mean |u_k - u_(k-1)| tolerated (V/step; the defaults reach about 0.01) and cost above it (deg per V/step).
CHATTERING_LIMIT_V_PER_STEP = 0.02
CHATTERING_COST_DEG_PER_V = 10.0

#: Named scenario sets of the robustness campaign: name -> the full matrix (else its test subset).
SCENARIO_SETS = {"subset": False, "full": True}
#: Objectives: ``worst``, the worst scenario cost (deg); ``goals``, the worst ratio of a scenario's
#: cost to its goal bound (:func:`~circhyd_ros.report.robustness.goal_bound_deg`; below 1: every
#: accuracy goal of issue 14 met on the set).
OBJECTIVES = {"worst": "deg", "goals": "x goal"}


def search_space(law: str) -> dict[str, tuple[float, float]]:
    """``{gain: (low, high)}`` of ``law`` from :data:`SEARCH_SPACE` and the parameter specs."""
    if law not in SEARCH_SPACE:
        raise ValueError(f"no search space for law {law!r}; choose from {', '.join(SEARCH_SPACE)}")
    specs = {s.name: s for s in parameter_groups()[law].specs()}
    out = {}
    for name, rule in SEARCH_SPACE[law].items():
        spec = specs[name]
        low, high = rule if isinstance(rule, tuple) else (spec.default / rule, spec.default * rule)
        low = max(low, spec.low) if spec.low is not None else low
        high = min(high, spec.high) if spec.high is not None else high
        if not 0.0 < low < high:
            raise ValueError(f"{law}.{name}: empty log-uniform range [{low:g}, {high:g}]")
        out[name] = (float(low), float(high))
    return out


def starting_gains(law: str, params: Any = None) -> dict[str, float]:
    """The searched gains of ``params`` (the law's parameter group; default: its defaults), the
    study's first trial."""
    params = parameter_groups()[law]() if params is None else params
    return {name: float(getattr(params, name)) for name in SEARCH_SPACE[law]}


def suggest_gains(trial, law: str) -> dict[str, float]:
    """Sample ``law``'s gains in ``trial`` (log-uniform, fixed ranges); :data:`ORDERED` pairs sorted."""
    gains = {name: float(trial.suggest_float(name, low, high, log=True))
             for name, (low, high) in search_space(law).items()}
    for first, second in ORDERED:
        if first in gains and second in gains and gains[first] > gains[second]:
            gains[first], gains[second] = gains[second], gains[first]
    return gains


def tuning_scenarios(law: str, scenario_set: str = "subset", names: Sequence[str] = (),
                     duration: float | None = None) -> list[Scenario]:
    """The robustness scenarios of ``scenario_set`` (or of ``names`` from the full matrix) for ``law``."""
    if names:
        matrix = {s.name: s for s in scenario_matrix(full=True, laws=[law], duration=duration)}
        unknown = [n for n in names if n not in matrix]
        if unknown:
            raise ValueError(f"unknown scenario(s) {', '.join(unknown)}; see docs/robustness.md")
        return [matrix[n] for n in names]
    if scenario_set not in SCENARIO_SETS:
        raise ValueError(f"unknown scenario set {scenario_set!r}; choose from {', '.join(SCENARIO_SETS)}")
    return scenario_matrix(full=SCENARIO_SETS[scenario_set], laws=[law], duration=duration)


def with_gains(scenarios: Sequence[Scenario], gains: Mapping[str, float]) -> list[Scenario]:
    """``scenarios`` with the law's ``gains`` set (on top of each scenario's own changes)."""
    return [dataclasses.replace(s, controller=tuple({**dict(s.controller), **gains}.items())) for s in scenarios]


def scenario_cost(row: Mapping[str, Any]) -> float:
    """max |e| (deg) plus the saturation and chattering costs; :data:`FAILED_COST_DEG` for a failed run."""
    err = row.get("max_abs_error_deg")
    if row.get("status") != "ok" or row.get("end_stop") or not (isinstance(err, float) and math.isfinite(err)):
        return FAILED_COST_DEG
    saturation = float(row.get("saturation_percent") or 0.0)
    chattering = float(row.get("chattering_v_per_step") or 0.0)
    cost = (err + SATURATION_COST_DEG_PER_PERCENT * saturation
            + CHATTERING_COST_DEG_PER_V * max(0.0, chattering - CHATTERING_LIMIT_V_PER_STEP))
    return min(cost, FAILED_COST_DEG)


def objective(rows: Sequence[Mapping[str, Any]], bounds: Mapping[str, float] | None = None) -> float:
    """The study's objective: the worst :func:`scenario_cost` over the set (deg), or with
    ``bounds`` (scenario -> goal bound, deg) the worst ratio cost / bound."""
    if bounds is None:
        return max(scenario_cost(row) for row in rows)
    return max(scenario_cost(row) / bounds[row["scenario"]] for row in rows)


def goal_bounds(law: str, scenarios: Sequence[Scenario], output_dir: str | Path, *, executor=None,
                jobs: int | None = None) -> dict[str, float]:
    """Scenario -> the goal bound (deg) of ``law`` there, from the other laws' defaults run on the
    same scenarios (cached in ``output_dir``/cache like the trials' runs)."""
    from ..core.control.registry import LAWS

    others = [dataclasses.replace(s, law=o, controller=()) for s in scenarios for o in LAWS if o != law]
    rows = run_campaign(others, output_dir, executor=executor, jobs=jobs, progress=None)
    out = {}
    for s in scenarios:
        mine = [r for r in rows if r["scenario"] == s.name]
        bound = goal_bound_deg({"scenario": s.name, "trajectory": s.trajectory, "payload_kg": s.payload_kg,
                                "nominal": s.nominal}, mine)
        if bound is None or not bound > 0.0:
            raise ValueError(f"{s.name}: no goal bound (the other laws' runs: "
                             f"{', '.join(str(r.get('status')) for r in mine)})")
        out[s.name] = bound
    return out


def evaluate_gains(law: str, gains: Mapping[str, float], scenarios: Sequence[Scenario], output_dir: str | Path,
                   *, executor=None, jobs: int | None = None,
                   bounds: Mapping[str, float] | None = None) -> tuple[float, list[dict[str, Any]]]:
    """(objective, rows) of ``gains`` on ``scenarios``; runs cached in ``output_dir``/cache.

    Gains the law refuses together (e.g. integral_gain >= c1 c2: (11) not Hurwitz) are not run:
    every scenario's row is 'failed' with the reason."""
    try:
        parameter_groups()[law]().updated(dict(gains))
    except ValueError as exc:
        rows = [{"scenario": s.name, "law": law, "status": "failed", "note": str(exc)} for s in scenarios]
        return objective(rows, bounds), rows
    rows = run_campaign(with_gains(scenarios, gains), output_dir, executor=executor, jobs=jobs, progress=None)
    return objective(rows, bounds), rows


def _study_identity(law: str, scenarios: Sequence[Scenario], objective_name: str) -> dict[str, Any]:
    return {"law": law, "scenarios": [s.name for s in scenarios], "durations": [s.duration for s in scenarios],
            "objective": objective_name}


class StudyMismatchError(ValueError):
    """The stored study searched another law or scenario set."""


def run_study(law: str, scenarios: Sequence[Scenario], output_dir: str | Path, *, trials: int, seed: int = 0,
              storage: str | None = None, study_name: str | None = None, executor=None, jobs: int | None = None,
              progress: Callable[[str], None] | None = print, objective_name: str = "worst",
              start: Mapping[str, float] | None = None):
    """Run (or continue) the study until it holds ``trials`` complete trials; returns it.

    ``objective_name`` is a key of :data:`OBJECTIVES`; ``goals`` first runs the other laws on the
    set (:func:`goal_bounds`).  ``start``: the first trial's gains (default :func:`starting_gains`).
    The first trial of a new study is :func:`starting_gains`.  The sampler is
    ``TPESampler(seed=seed + trials already in the study)``: the same command gives the same
    trials, and a resumed study does not replay the random draws it started with.
    """
    import optuna

    out = Path(output_dir)
    out.mkdir(parents=True, exist_ok=True)
    storage = storage or f"sqlite:///{(out / 'study.db').resolve()}"
    study_name = study_name or f"{law}_tune"
    if objective_name not in OBJECTIVES:
        raise ValueError(f"unknown objective {objective_name!r}; choose from {', '.join(OBJECTIVES)}")
    unit = OBJECTIVES[objective_name]
    identity = _study_identity(law, scenarios, objective_name)
    optuna.logging.set_verbosity(optuna.logging.ERROR)   # tune prints its own lines; errors propagate
    existing = optuna.create_study(study_name=study_name, storage=storage, direction="minimize",
                                   load_if_exists=True)
    stored = existing.user_attrs.get("identity")
    if stored is None:
        for key, value in identity.items():
            existing.set_user_attr(key, value)
        existing.set_user_attr("identity", identity)
        existing.set_user_attr("seed", seed)
    elif {"objective": "worst", **stored} != identity:     # a study stored before objectives were named
        raise StudyMismatchError(f"study {study_name!r} in {storage} searched law {stored['law']} on "
                                 f"{', '.join(stored['scenarios'])} for objective {stored.get('objective', 'worst')}; use another --output, --storage or --study-name")
    started_with = len(existing.trials)
    study = optuna.load_study(study_name=study_name, storage=storage,
                              sampler=optuna.samplers.TPESampler(seed=seed + started_with))
    if started_with == 0:
        study.enqueue_trial(dict(start) if start is not None else starting_gains(law))

    def complete() -> int:
        return sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)

    todo = trials - complete()
    if progress is not None:
        progress(f"tune: {law} on {len(scenarios)} scenarios, study {study_name!r}: {complete()} trials done, "
                 f"{max(todo, 0)} to run")
    clock = time.perf_counter()
    ran = 0
    own_pool = executor is None and jobs != 1
    if own_pool:          # one pool for the whole study, not one per trial
        from .executor import local_executor

        executor = local_executor(jobs)
    bounds: dict[str, float] | None = None

    def cost(row: Mapping[str, Any]) -> float:
        return scenario_cost(row) / (bounds[row["scenario"]] if bounds else 1.0)

    def trial_objective(trial) -> float:
        nonlocal ran
        gains = suggest_gains(trial, law)
        trial.set_user_attr("gains", gains)
        value, rows = evaluate_gains(law, gains, scenarios, out, executor=executor, jobs=jobs, bounds=bounds)
        worst = max(rows, key=cost)
        for row in rows:
            trial.set_user_attr(f"cost/{row['scenario']}", cost(row))
            trial.set_user_attr(f"max_abs_error_deg/{row['scenario']}", row.get("max_abs_error_deg"))
        trial.set_user_attr("worst_scenario", worst["scenario"])
        ran += 1
        if progress is not None:
            elapsed = time.perf_counter() - clock
            best = min([value] + [t.value for t in study.trials if t.value is not None])
            progress(f"[{ran:>{len(str(todo))}}/{todo}] trial {trial.number}: {value:.4g} {unit} "
                     f"(worst {worst['scenario']}, {worst.get('status')}), best {best:.4g} {unit}  "
                     f"elapsed {elapsed:.0f} s, ETA {elapsed / ran * (todo - ran):.0f} s")
        return value

    finished = False
    try:
        if objective_name == "goals":
            bounds = goal_bounds(law, scenarios, out, executor=executor, jobs=jobs)
            study.set_user_attr("goal_bounds_deg", bounds)
            if progress is not None:
                progress("tune: goal bounds (deg) " + ", ".join(f"{k} {v:.4g}" for k, v in bounds.items()))
        while complete() < trials:
            study.optimize(trial_objective, n_trials=trials - complete(), catch=(), gc_after_trial=False)
        finished = True
    finally:
        if own_pool:      # interrupted: do not wait for the runs under way
            executor.shutdown(wait=finished, cancel_futures=True)
    return study


TRIAL_COLUMNS = ("number", "state", "value", "worst_scenario")


def trial_rows(study) -> tuple[list[dict[str, Any]], list[str]]:
    """One row per trial (number, state, objective, gains, per-scenario costs) and its columns."""
    gains = list(dict.fromkeys(name for t in study.trials for name in t.user_attrs.get("gains", {})))
    extra = list(dict.fromkeys(k for t in study.trials for k in t.user_attrs if "/" in k))
    rows = []
    for t in study.trials:
        rows.append({"number": t.number, "state": t.state.name, "value": t.value,
                     "worst_scenario": t.user_attrs.get("worst_scenario"),
                     **{g: t.user_attrs.get("gains", {}).get(g) for g in gains}, **{k: t.user_attrs.get(k) for k in extra}})
    return rows, [*TRIAL_COLUMNS, *gains, *extra]


def _yaml_float(value: float) -> str:
    """The shortest text that reads back as ``value`` and that every YAML 1.1 loader takes for a
    float (``3.0e-05``, not ``3e-05``)."""
    text = repr(float(value))
    mantissa, _, exponent = text.partition("e")
    return f"{mantissa}.0e{exponent}" if exponent and "." not in mantissa else text


def parameter_file_text(law: str, gains: Mapping[str, float], header: Sequence[str] = ()) -> str:
    """A ROS parameter file (the layout of config/*.yaml) setting ``law`` and its ``gains``."""
    lines = [f"# {line}" if line else "#" for line in header]
    lines += ["/**/controller:", "  ros__parameters:", f"    law: {law}", f"    {law}:"]
    lines += [f"      {name}: {_yaml_float(value)}" for name, value in gains.items()]
    return "\n".join(lines) + "\n"


def write_study(study, output_dir: str | Path, command: str) -> list[Path]:
    """best_gains.yaml, trials.csv, optimization_history.png and param_importances.png."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import optuna
    from optuna.visualization import matplotlib as optuna_plots

    out = Path(output_dir)
    law = study.user_attrs["law"]
    unit = OBJECTIVES[study.user_attrs.get("objective", "worst")]
    best = study.best_trial
    first = study.trials[0]
    header = [f"Best gains of the circhyd tune study {study.study_name!r}: trial {best.number} of {len(study.trials)},",
              f"objective {best.value:.6g} {unit} (worst case {best.user_attrs.get('worst_scenario')}; "
              f"the starting gains, trial 0: {first.value:.6g} {unit})",
              f"over {', '.join(study.user_attrs['scenarios'])}. Made by: {command}",
              f"Load with: circhyd run --params-file {out / 'best_gains.yaml'}"]
    written = [out / "best_gains.yaml", out / "trials.csv"]
    written[0].write_text(parameter_file_text(law, best.user_attrs["gains"], header))
    rows, columns = trial_rows(study)
    written[1].write_text(csv_text(rows, columns))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        plots = [("optimization_history.png", optuna_plots.plot_optimization_history)]
        if sum(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials) >= 2:
            plots.append(("param_importances.png", optuna_plots.plot_param_importances))
        for name, plot in plots:
            ax = plot(study)
            ax.figure.set_size_inches(8.0, 5.0)
            ax.figure.tight_layout()
            ax.figure.savefig(out / name, dpi=110)
            plt.close(ax.figure)
            written.append(out / name)
    return written

