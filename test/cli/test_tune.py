"""``circhyd tune``: a tiny study is reproducible, resumes from its SQLite file and writes a
parameter file that run_experiment loads and that reproduces the reported figure."""
from __future__ import annotations

import csv
import subprocess
import sys

import pytest

from circhyd_ros.cli.tune import main as tune
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.core.closed_loop import simulate
from circhyd_ros.report.tuning import (FAILED_COST_DEG, SEARCH_SPACE, goal_bounds, objective, parameter_file_text,
                                       scenario_cost, search_space, starting_gains, tuning_scenarios)
from circhyd_ros.ros.node_params import experiment_from_files

SCENARIO = "paper_sine_0kg"
ARGS = ["--law", "afsmc", "--scenarios", f"{SCENARIO},gait_1.0s_10kg", "--duration", "0.4", "--jobs", "1",
        "--seed", "7", "--quiet"]


def _accepted(gains) -> bool:
    """The law takes these gains together (else the trial is failed without a run)."""
    from circhyd_ros.core.control.afsmc import AfsmcParameters

    try:
        AfsmcParameters().updated(gains)
    except ValueError:
        return False
    return True


def _trials(out):
    with open(out / "trials.csv", newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def study_dirs(tmp_path_factory):
    a, b, c = (tmp_path_factory.mktemp(n) for n in "abc")
    assert tune([*ARGS, "--trials", "4", "--output", str(a)]) == 0
    assert tune([*ARGS, "--trials", "4", "--output", str(b)]) == 0
    assert tune([*ARGS, "--trials", "2", "--output", str(c)]) == 0
    return a, b, c


def test_same_seed_same_trials(study_dirs):
    a, b, _ = study_dirs
    assert (a / "trials.csv").read_text() == (b / "trials.csv").read_text()
    rows = _trials(a)
    assert [r["number"] for r in rows] == ["0", "1", "2", "3"] and {r["state"] for r in rows} == {"COMPLETE"}
    assert len({r["c1"] for r in rows}) == 4            # four different gain sets
    start = starting_gains("afsmc")
    assert {g: float(rows[0][g]) for g in start} == start   # trial 0: the starting gains
    for name, (low, high) in search_space("afsmc").items():
        assert all(low <= float(r[name]) <= high for r in rows)
    assert all(float(r["gain_min"]) <= float(r["gain_max"]) for r in rows)
    for name in ("best_gains.yaml", "optimization_history.png", "param_importances.png", "study.db"):
        assert (a / name).stat().st_size > 0


def test_a_rerun_continues_the_study(study_dirs):
    a, _, c = study_dirs
    before = _trials(c)
    assert len(before) == 2
    assert before == _trials(a)[:2]        # the same first trials as the study run in one go
    assert tune([*ARGS, "--trials", "3", "--output", str(c)]) == 0
    after = _trials(c)
    assert after[:2] == before and len(after) == 3 and after[2]["c1"] not in {r["c1"] for r in before}
    assert tune([*ARGS, "--trials", "3", "--output", str(c)]) == 0
    assert _trials(c) == after             # complete: nothing more to run


def test_the_parameter_file_reproduces_the_reported_figure(study_dirs):
    a, _, _ = study_dirs
    rows = _trials(a)
    best = min(rows, key=lambda r: float(r["value"]))
    path = a / "best_gains.yaml"
    config = experiment_from_files([path], duration=0.4, payload_kg=0.0)
    assert config.law == "afsmc"
    assert {g: getattr(config.controller_params, g) for g in SEARCH_SPACE["afsmc"]} == {
        g: float(best[g]) for g in SEARCH_SPACE["afsmc"]}
    figure = simulate(config).metrics["max_abs_error_deg"]
    assert figure == pytest.approx(float(best[f"max_abs_error_deg/{SCENARIO}"]), rel=1e-12)
    assert f"objective {float(best['value']):.6g} deg" in path.read_text()


def test_the_parameter_file_loads_as_ros_parameters(study_dirs):
    """rclpy's loader (ros2 param load) reads every gain back; one whose str() YAML 1.1 does not take
    for a float (3e-05: no '.') it reads as a string: it re-parses str(value) (rclpy/parameter.py, Jazzy 7.1.6),
    as for config/paper_gains.yaml's gamma_1.  --params-file (rcl's parser) reads doubles."""
    import yaml
    from rclpy.parameter import parameter_dict_from_yaml_file

    a, _, _ = study_dirs
    best = min(_trials(a), key=lambda r: float(r["value"]))
    params = parameter_dict_from_yaml_file(str(a / "best_gains.yaml"), use_wildcard=True,
                                           target_nodes=["/**/controller"])   # the key, as in config/*.yaml
    values = {name: p.value for name, p in params.items()}
    assert values["law"].string_value == "afsmc"
    for gain in SEARCH_SPACE["afsmc"]:
        value, expected = values[f"afsmc.{gain}"], float(best[gain])
        if isinstance(yaml.safe_load(str(expected)), str):    # '3e-05' (YAML 1.1 wants '3.0e-05')
            assert (value.type, value.string_value) == (4, str(expected))   # PARAMETER_STRING
        else:
            assert (value.type, value.double_value) == (3, expected)        # PARAMETER_DOUBLE


def test_cost_and_objective():
    ok = {"status": "ok", "end_stop": False, "max_abs_error_deg": 0.2, "saturation_percent": 0.0,
          "chattering_v_per_step": 0.01}
    assert scenario_cost(ok) == 0.2
    assert scenario_cost({**ok, "saturation_percent": 2.0}) == pytest.approx(2.2)
    assert scenario_cost({**ok, "chattering_v_per_step": 0.12}) == pytest.approx(1.2)
    assert scenario_cost({**ok, "status": "unstable"}) == FAILED_COST_DEG
    assert scenario_cost({**ok, "end_stop": True}) == FAILED_COST_DEG
    assert objective([ok, {**ok, "max_abs_error_deg": 0.5}]) == 0.5


def test_goals_objective_is_the_worst_ratio_to_the_goal_bound():
    ok = {"status": "ok", "end_stop": False, "saturation_percent": 0.0, "chattering_v_per_step": 0.01}
    rows = [{**ok, "scenario": "a", "max_abs_error_deg": 0.2}, {**ok, "scenario": "b", "max_abs_error_deg": 0.1}]
    assert objective(rows, {"a": 0.4, "b": 0.05}) == pytest.approx(2.0)
    assert objective(rows, {"a": 0.1, "b": 0.5}) == pytest.approx(2.0)
    assert objective(rows, {"a": 0.4, "b": 0.5}) < 1.0            # every goal met


def test_goal_bounds_come_from_the_other_laws_runs(tmp_path):
    scenarios = tuning_scenarios("afsmc", names=["paper_sine_0kg"], duration=0.4)
    bounds = goal_bounds("afsmc", scenarios, tmp_path, jobs=1)
    cached = [p.name for p in (tmp_path / "cache").iterdir()]
    assert sorted(name.split("_")[-2] for name in cached) == sorted(set(LAWS) - {"afsmc"})   # the other laws
    import json
    errs = [json.loads(p.read_text())["max_abs_error_deg"] for p in (tmp_path / "cache").iterdir()]
    assert bounds == {"paper_sine_0kg": pytest.approx(1.1 * min(errs))}    # a 0.4 s run: no absolute goal


def test_gains_the_law_refuses_are_a_failed_trial_not_run(tmp_path):
    from circhyd_ros.report.tuning import evaluate_gains

    scenarios = tuning_scenarios("afsmc", names=["paper_sine_0kg"], duration=0.4)
    value, rows = evaluate_gains("afsmc", {"c1": 1000.0, "c2": 10.0, "integral_gain": 1.0e5}, scenarios, tmp_path)
    assert value == FAILED_COST_DEG and rows[0]["status"] == "failed" and "Hurwitz" in rows[0]["note"]
    assert not (tmp_path / "cache").exists()


def test_widened_search_space_holds_the_remedies_and_stays_valid():
    space = search_space("afsmc")
    for remedy in ("integral_gain", "adaptation_filter_hz", "e_modification", "adaptation_dead_zone",
                   "gamma_1", "gamma_3"):
        low, high = space[remedy]
        assert low < starting_gains("afsmc")[remedy] < high
    assert space["phi_2_initial"] == (0.32, 0.46)      # inside the projection bounds (21)


def test_a_goals_study_runs_and_names_its_unit(tmp_path):
    out = tmp_path / "g"
    assert tune([*ARGS, "--trials", "2", "--objective", "goals", "--output", str(out)]) == 0
    assert "x goal" in (out / "best_gains.yaml").read_text()
    assert tune([*ARGS, "--trials", "3", "--output", str(out)]) == 1     # the stored study's objective is goals


def test_start_takes_the_first_trial_from_a_parameter_file(study_dirs, tmp_path):
    a, _, _ = study_dirs
    best = min(_trials(a), key=lambda r: float(r["value"]))
    out = tmp_path / "s"
    assert tune([*ARGS, "--trials", "1", "--start", str(a / "best_gains.yaml"), "--output", str(out)]) == 0
    [first] = _trials(out)
    assert {g: float(first[g]) for g in SEARCH_SPACE["afsmc"]} == {g: float(best[g]) for g in SEARCH_SPACE["afsmc"]}
    assert first["value"] == best["value"]


def test_parameter_file_floats_read_as_floats():
    import yaml

    text = parameter_file_text("pid", {"kp": 3e-05, "ki": 12.5})
    assert "kp: 3.0e-05" in text
    assert yaml.safe_load(text)["/**/controller"]["ros__parameters"]["pid"] == {"kp": 3e-05, "ki": 12.5}


@pytest.mark.parametrize("args, message", [
    (["--trials", "0"], "--trials must be at least 1"),
    (["--scenarios", "nowhere"], "unknown scenario(s) nowhere"),
    (["--scheduler", "localhost:8786"], "expected tcp://HOST:PORT"),
    (["--law", "bang_bang"], "invalid choice"),
    (["--start", "/nonexistent/gains.yaml"], "does not exist"),
])
def test_bad_input_is_one_line(args, message, tmp_path):
    result = subprocess.run([sys.executable, "-m", "circhyd_ros.cli.main", "tune", *args, "--output", str(tmp_path)],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 2
    assert result.stderr.count("\n") == 1 and message in result.stderr, result.stderr


def test_the_fast_engine_gives_the_same_study(study_dirs, tmp_path, monkeypatch):
    import circhyd_ros.core.fast.simulate as fast_core
    a, _, _ = study_dirs
    calls = []
    real = fast_core.simulate_fast
    monkeypatch.setattr(fast_core, "simulate_fast", lambda *args, **kw: calls.append(1) or real(*args, **kw))
    assert tune([*ARGS, "--trials", "4", "--engine", "fast", "--output", str(tmp_path)]) == 0
    core, fast = _trials(a), _trials(tmp_path)
    run = [r for r in fast if _accepted({g: float(r[g]) for g in SEARCH_SPACE["afsmc"]})]
    assert run and len(calls) == 2 * len(run)   # every run of the trials the law accepts x 2 scenarios, compiled
    assert [r["value"] for r in fast] == [r["value"] for r in core]
