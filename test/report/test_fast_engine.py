"""The campaigns on the fast engine: simulate_guarded and run_scenario give the core's figures."""
from __future__ import annotations

import dataclasses

import pytest

from circhyd_ros.core.closed_loop import ExperimentConfig
from circhyd_ros.report.comparison import simulate_guarded
from circhyd_ros.report.robustness import Scenario, run_scenario


def _same_outcome(config, abort_error_deg):
    core = simulate_guarded(config, abort_error_deg)
    fast = simulate_guarded(config, abort_error_deg, engine="fast")
    assert fast[1:] == core[1:]                      # status, note, stopped_at
    assert fast[0].metrics["max_abs_error_deg"] == pytest.approx(core[0].metrics["max_abs_error_deg"], rel=1e-9)
    assert fast[0]["angle"].shape == core[0]["angle"].shape
    return core


def test_guarded_run_agrees():
    status = _same_outcome(ExperimentConfig(law="afsmc", duration=1.0), 30.0)[1]
    assert status == "ok"


def test_the_abort_threshold_stops_both_engines_at_the_same_sample():
    config = ExperimentConfig(law="pid", duration=3.0)
    _, status, note, stopped = _same_outcome(config, 1.0e-3)       # 0.001 deg: trips at once
    assert status == "unstable" and stopped < config.duration and "stopped at" in note


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="engine must be one of core, fast"):
        simulate_guarded(ExperimentConfig(duration=0.1), engine="gpu")


def test_a_scenario_row_is_the_same_on_both_engines():
    s = Scenario("short_gait", "afsmc", trajectory="gait_1.0s", duration=1.0, payload_kg=10.0,
                 plant=(("coulomb_friction", 2.0),))
    core, fast = run_scenario(s), run_scenario(dataclasses.replace(s, engine="fast"))
    assert core["status"] == "ok"
    assert s.key() == dataclasses.replace(s, engine="fast").key()      # one cache for both engines
    for key, value in core.items():
        if key == "wall_time_s":
            continue
        if isinstance(value, float):
            assert fast[key] == pytest.approx(value, rel=1e-9, abs=1e-12), key
        else:
            assert fast[key] == value, key


def test_the_comparison_is_the_same_on_both_engines():
    from circhyd_ros.report.comparison import comparison_runs, run_comparison

    core, fast = (run_comparison(comparison_runs(["smc", "afsmc"], ["tuned"], [2], 1.0, engine), jobs=1,
                                 progress=None) for engine in ("core", "fast"))
    for a, b in zip(core, fast):
        assert a.status == b.status == "ok"
        assert b.metrics["max_abs_error_deg"] == pytest.approx(a.metrics["max_abs_error_deg"], rel=1e-9)


def test_compare_cli_rejects_an_unknown_engine(capsys):
    from circhyd_ros.cli.compare import main

    with pytest.raises(SystemExit):
        main(["--engine", "gpu", "--quick"])
    assert "invalid choice: 'gpu'" in capsys.readouterr().err
