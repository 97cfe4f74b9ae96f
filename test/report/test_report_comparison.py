"""The 16-run comparison on short runs: every row, the files, the paper's reports, unstable rows."""
import csv
import json
import math
import struct
from pathlib import Path

import pytest

from circhyd_ros.cli import compare
from circhyd_ros.core.control.registry import LAWS
from circhyd_ros.report import comparison
from circhyd_ros.report.comparison import (PAPER_REPORTED, RunOutcome, RunSpec, comparison_markdown,
                                           comparison_runs, run_comparison, run_one)


def test_the_default_comparison_has_sixteen_runs():
    specs = comparison_runs()
    assert len(specs) == 4 * len(LAWS) and len({s.slug for s in specs}) == len(specs)
    assert {(s.case, s.payload_kg) for s in specs} == {(1, 0.0), (2, 10.0)}
    assert [s.law for s in specs[:len(LAWS)]] == list(LAWS)
    for s in specs:
        assert s.duration == 40.0
        if s.gains == "paper":
            assert len(s.params_files) == 1 and Path(s.params_files[0]).is_file()
            assert Path(s.params_files[0]).name == "paper_gains.yaml"
        else:
            assert s.params_files == ()


@pytest.mark.parametrize("kwargs, message", [
    ({"laws": ["lqr"]}, "unknown controller law"), ({"gains": ["mine"]}, "unknown gain set"),
    ({"cases": [3]}, "unknown case"), ({"duration": 0.0}, "duration"),
])
def test_bad_selections(kwargs, message):
    with pytest.raises(ValueError, match=message):
        comparison_runs(**kwargs)


def test_an_unstable_run_is_stopped_and_reported(monkeypatch):
    monkeypatch.setattr(comparison, "ABORT_GRACE_S", 0.2)
    spec = comparison_runs(["afsmc"], ["paper"], [1], duration=3.0)[0]
    outcome = run_one(spec)
    assert outcome.status == "unstable"
    assert "|e| > 30 deg" in outcome.note and outcome.stopped_at_s < 0.5
    assert len(outcome.series["time"]) == round(outcome.stopped_at_s / 1e-3)
    assert outcome.metrics["max_abs_error_deg"] > 30.0
    assert outcome.row()["paper_reported"] == PAPER_REPORTED[(1, "afsmc")]


def test_a_failing_run_is_an_outcome_not_an_exception(tmp_path):
    outcome = run_one(RunSpec(1, "pid", "tuned", 1.0, (str(tmp_path / "missing.yaml"),)))
    assert outcome.status == "failed" and "missing.yaml" in outcome.note
    text = comparison_markdown([outcome])
    assert "| 1 (0 kg) | PID | tuned | failed: " in text


def test_in_process_comparison_with_a_record_hook(tmp_path):
    recorded, lines = [], []

    def record(result, path):
        recorded.append((result.config.law, result.config.plant.payload_mass_kg, Path(path)))

    specs = comparison_runs(["pid", "smc"], ["tuned"], duration=1.0)
    outcomes = run_comparison(specs, jobs=1, record=record, output_dir=tmp_path, progress=lines.append)
    assert [o.spec for o in outcomes] == specs
    assert all(o.status == "ok" for o in outcomes)
    assert [(law, payload) for law, payload, _ in recorded] == [("pid", 0.0), ("smc", 0.0), ("pid", 10.0),
                                                                ("smc", 10.0)]
    assert [p for _, _, p in recorded] == [tmp_path / "runs" / f"{s.slug}.mcap" for s in specs]
    assert all(o.recording for o in outcomes)
    assert len(lines) == 4 and lines[0].startswith("[1/4] case 1 pid") and "ETA" in lines[-1]
    with pytest.raises(ValueError, match="output directory"):
        run_comparison(specs, jobs=1, record=record)


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    return struct.unpack(">II", data[16:24])


def test_compare_cli_quick_in_two_processes(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = compare.main(["--quick", "--duration", "1", "--laws", "pid,afsmc", "--jobs", "2", "--output", str(out)])
    assert rc == 0
    stdout = capsys.readouterr().out
    assert stdout.count("ETA") == 8 and "8 runs" in stdout
    rows = list(csv.DictReader((out / "comparison.csv").open()))
    assert {(r["case"], r["law"], r["gains"]) for r in rows} == {
        (c, law, g) for c in ("1", "2") for law in ("pid", "afsmc") for g in ("tuned", "paper")}
    by_key = {(r["case"], r["law"], r["gains"]): r for r in rows}
    # the paper's SMC-family gains are unstable on the Table 2 plant: reported, not a crash
    assert by_key[("1", "afsmc", "paper")]["status"] == "unstable"
    assert by_key[("1", "afsmc", "tuned")]["status"] == "ok"
    assert float(by_key[("1", "afsmc", "tuned")]["max_abs_error_deg"]) < 1.0
    for r in rows:
        assert math.isfinite(float(r["max_abs_error_deg"]))
        assert r["window_start_s"] and r["phi_hat_1_final"] and r["k_fs_final"]
    md = (out / "comparison.md").read_text()
    table = [line for line in md.splitlines() 
             if line.startswith("| ") and ("(0 kg)" in line or "(10 kg)" in line)]
    assert len(table) == 8
    assert "-1.2 deg ~ 1.4 deg" in md and "+-1 deg" in md and "+-0.8 deg" in md
    assert "from -1.2 deg to -1.4 deg" in md and "remain almost unchanged" in md
    for name in ("case1.png", "case2.png", "case1_paper_gains.png", "case2_paper_gains.png"):
        assert png_size(out / name) == (800, 500)
    docs = sorted((out / "runs").glob("*.json"))
    assert len(docs) == 8
    doc = json.loads((out / "runs" / "case2_pid_tuned.json").read_text())
    assert doc["payload_kg"] == 10.0 and doc["status"] == "ok" and "rms_u_v" in doc["metrics"]


def test_compare_cli_usage_errors(tmp_path, capsys):
    assert compare.main(["--laws", "lqr", "--output", str(tmp_path)]) == 2
    assert "unknown controller law" in capsys.readouterr().err
    with pytest.raises(SystemExit) as info:
        compare.main(["--duration", "-1"])
    assert info.value.code == 2


def test_markdown_of_diverged_values():
    outcome = RunOutcome(RunSpec(2, "asmc", "tuned", 1.0), "diverged", note="non-finite error or command",
                         metrics={"window_start_s": 0.5, "max_abs_error_deg": math.inf,
                                  "rms_error_deg": math.nan, "saturation_fraction": 1.0,
                                  "phi_hat_final": [math.nan, 0.3, 1e-3], "k_fs_final": 1e-3})
    text = comparison_markdown([outcome])
    assert "| 2 (10 kg) | ASMC | tuned | diverged: non-finite error or command | >= 0.5 | inf | nan |" in text
    assert "not compared" in text
