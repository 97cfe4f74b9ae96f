"""The robustness campaign: scenarios as data, the executor, the cache, the goals on a subset."""
from __future__ import annotations

import dataclasses
import pickle
from concurrent.futures import ThreadPoolExecutor

import pytest

from circhyd_ros.cli import robustness as cli
from circhyd_ros.report.robustness import (LAWS, Scenario, error_goal_deg, goal_bound_deg, goal_failures,
                                           run_campaign, run_scenario, scenario_matrix, write_campaign)


def test_scenarios_are_small_picklable_data_with_stable_keys():
    matrix = scenario_matrix()
    assert len({(s.name, s.law) for s in matrix}) == len(matrix)
    assert {s.law for s in matrix} == set(LAWS)
    assert pickle.loads(pickle.dumps(matrix)) == matrix
    s = next(s for s in matrix if s.law == "afsmc")
    assert s.key() == Scenario(**dataclasses.asdict(s)).key()
    assert s.key() != dataclasses.replace(s, controller=(("c1", 30000.0),)).key()   # changed gains: re-run
    assert any(s.duration >= 600.0 for s in matrix)
    names = {s.name for s in matrix}
    for needed in ("paper_sine_20kg", "gait_1.6s_x1.2_10kg", "multisine_2.5hz_10kg", "smooth_step_20deg_10kg",
                   "gait_1.0s_10kg_bulk_modulus_x0.7", "gait_1.0s_10kg_friction_servo", "gait_1.0s_10kg_delay_0.5ms"):
        assert needed in names


def test_perturbed_scenario_builds_the_perturbed_plant():
    s = Scenario("x", "smc", factors=(("inertia", 1.3),), plant=(("coulomb_friction", 2.0),), payload_kg=5.0,
                 computation_delay=4e-4, sensor_seed=7)
    c = s.config()
    assert c.plant.inertia == pytest.approx(0.078) and c.plant.coulomb_friction == 2.0
    assert c.plant.payload_mass_kg == 5.0 and c.timing.computation_delay == 4e-4 and c.sensor.seed == 7


def test_campaign_resumes_from_its_cache_and_takes_any_executor(tmp_path):
    scenarios = [Scenario("short", law, duration=1.0) for law in ("smc", "pid")]
    lines: list[str] = []
    with ThreadPoolExecutor(2) as pool:
        rows = run_campaign(scenarios, tmp_path, executor=pool, progress=lines.append)
    assert [r["law"] for r in rows] == ["smc", "pid"] and all(r["status"] == "ok" for r in rows)
    assert "0 cached, 2 to run" in lines[0]
    again: list[str] = []
    assert run_campaign(scenarios, tmp_path, jobs=1, progress=again.append) == rows
    assert "2 cached, 0 to run" in again[0] and len(again) == 1
    written = write_campaign(rows, tmp_path, "robustness test")
    assert [p.name for p in written] == ["robustness.md", "robustness.csv", "robustness_heatmap.png"]
    assert "| short |" in (tmp_path / "robustness.md").read_text()


def test_goal_failures_name_what_is_missed():
    rows = [{"scenario": "paper_sine_0kg", "law": "afsmc", "trajectory": "paper_sine", "payload_kg": 0.0,
             "nominal": True, "status": "ok", "max_abs_error_deg": 0.25, "saturation_percent": 0.0,
             "end_stop": False, "at_bound_longest_s": 3.0},
            {"scenario": "paper_sine_0kg", "law": "pid", "trajectory": "paper_sine", "payload_kg": 0.0,
             "nominal": True, "status": "unstable", "max_abs_error_deg": 0.1, "end_stop": True}]
    text = "\n".join(goal_failures(rows))
    assert ">= 0.2 deg" in text and "1.1 x best other" in text and "projection bound for 3.0 s" in text
    assert "pid unstable, at an end stop" in text


def test_goal_bound_is_the_tightest_goal_of_the_scenario():
    sine = {"scenario": "paper_sine_20kg", "trajectory": "paper_sine", "payload_kg": 20.0, "nominal": True}
    gait = {**sine, "scenario": "gait_1.0s_x1.2_10kg", "trajectory": "gait_1.0s_x1.2", "payload_kg": 10.0}
    assert error_goal_deg(sine) == 0.2 and error_goal_deg(gait) == 0.3
    assert error_goal_deg({**gait, "payload_kg": 20.0}) is None and error_goal_deg({**sine, "nominal": False}) is None
    others = [{"law": "pid", "max_abs_error_deg": 0.05}, {"law": "smc", "max_abs_error_deg": 0.7},
              {"law": "asmc", "max_abs_error_deg": float("nan")}]
    assert goal_bound_deg(sine, others) == pytest.approx(0.055)           # 1.1 x PID's
    assert goal_bound_deg(gait, [{"law": "pid", "max_abs_error_deg": 1.0}]) == 0.3   # the absolute goal
    assert goal_bound_deg({**gait, "nominal": False}, [{"law": "smc", "max_abs_error_deg": 1.0}]) == 1.0  # ahead of SMC
    assert goal_bound_deg({**gait, "nominal": False, "payload_kg": 0.0},
                          [{"law": "smc", "max_abs_error_deg": 1.0}]) == pytest.approx(1.1)
    assert goal_bound_deg({**gait, "nominal": False}, []) is None


def test_cli_rejects_unknown_law(capsys):
    assert cli.main(["--laws", "lqr", "--output", "/nonexistent/x"]) == 2
    assert "unknown controller law" in capsys.readouterr().err


@pytest.fixture(scope="module")
def subset_rows(tmp_path_factory):
    """The subset of the matrix (the full matrix's rows for these scenarios), every law, in this process."""
    return run_campaign(scenario_matrix(full=False), tmp_path_factory.mktemp("subset"), jobs=1, progress=None)


def test_subset_meets_the_goals(subset_rows):
    """No law saturates, diverges or reaches an end stop; AFSMC meets issue 14's accuracy goals:
    < 0.2 deg on the paper's sine with 0 and 20 kg, < 0.3 deg on the 1.0 s stride with 10 kg,
    ahead of SMC with payload, within 10 % of the best other law on the stride, and its estimates
    never rest on a projection bound for more than 1 s.  (Within 10 % of the best law is not met
    on the paper's sine: PID 0.054-0.059 deg there, AFSMC 0.065-0.066, docs/robustness.md.)"""
    by = {(r["scenario"], r["law"]): r for r in subset_rows}
    for r in subset_rows:
        assert r["status"] == "ok" and not r["end_stop"] and r["saturation_percent"] == 0.0, r
    for payload in (0, 20):
        assert by[(f"paper_sine_{payload}kg", "afsmc")]["max_abs_error_deg"] < 0.2
    for name in ("paper_sine_20kg", "gait_1.0s_10kg"):
        afsmc = by[(name, "afsmc")]
        assert afsmc["max_abs_error_deg"] < by[(name, "smc")]["max_abs_error_deg"]
        assert afsmc["at_bound_longest_s"] <= 1.0
    gait = by[("gait_1.0s_10kg", "afsmc")]["max_abs_error_deg"]
    assert gait < 0.3
    assert gait <= 1.1 * min(by[("gait_1.0s_10kg", law)]["max_abs_error_deg"] for law in LAWS if law != "afsmc")


def test_estimates_do_not_drift_on_a_gait():
    """Issue 14's symptom: on a 1 s stride phi_hat_1 climbed to its bound and max |e| reached ~3 deg.

    With the previous defaults (REMEDIES["previous defaults (dead zone 100)"] as ``controller``)
    this test fails: see docs/robustness.md.
    """
    row = run_scenario(Scenario("gait_1.0s_0kg", "afsmc", "gait_1.0s", 40.0))
    assert row["status"] == "ok" and not row["end_stop"] and row["saturation_percent"] == 0.0
    assert row["at_bound_longest_s"] <= 1.0
    assert row["max_abs_error_deg"] < 0.3
