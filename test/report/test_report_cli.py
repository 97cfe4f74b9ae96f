"""The report command: good recordings, several recordings, and files it must refuse without a traceback."""
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from circhyd_ros.cli import report
from circhyd_ros.report.recordings import run_figures

DEG = 180.0 / math.pi
REPO = Path(__file__).resolve().parents[2]


def test_report_one_recording(analytic_file, tmp_path, capsys):
    out = tmp_path / "out"
    assert report.main([str(analytic_file), "--output", str(out)]) == 0
    captured = capsys.readouterr()
    assert "max |e|" in captured.out and "RMS e" in captured.out and captured.err == ""
    assert {p.name for p in out.iterdir()} == {"tracking.png", "adaptation.png", "metrics.json"}
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["max_abs_error_deg"] == pytest.approx(0.03 * DEG, rel=1e-9)
    assert metrics["rms_error_deg"] == pytest.approx(math.sqrt(0.01 ** 2 + 0.02 ** 2 / 2) * DEG, rel=1e-9)
    assert metrics["controller"] == "afsmc" and metrics["truncated"] is False


def test_report_several_recordings(analytic_file, make_recording, short, tmp_path, capsys):
    other = make_recording("other.mcap", short, topics=("measured_joint_states", "reference", "valve_command"))
    out = tmp_path / "cmp"
    assert report.main([str(analytic_file), str(other), "--label", "AFSMC", "--label", "measured only",
                        "--output", str(out)]) == 0
    assert (out / "analytic" / "adaptation.png").is_file()
    assert (out / "other" / "tracking.png").is_file()
    assert not (out / "other" / "adaptation.png").exists()     # no diagnostics recorded
    md = (out / "comparison.md").read_text()
    assert "| AFSMC |" in md and "| measured only |" in md and "angle: measured_angle" in md
    assert len((out / "comparison.csv").read_text().splitlines()) == 3
    assert (out / "comparison.png").is_file()
    assert "log time" in capsys.readouterr().err               # the valve_command fallback is told


def write(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    return path


@pytest.mark.parametrize("name, content, message", [
    ("garbage.mcap", bytes(range(256)) * 8, "not an MCAP file"),
    ("empty.mcap", b"", "empty file"),
    ("header_only.mcap", b"\x89MCAP0\r\n\x01", "truncated: reading stopped at byte 8 of 9"),
])
def test_report_refuses_bad_files(tmp_path, capsys, name, content, message):
    path = write(tmp_path, name, content)
    assert report.main([str(path), "--output", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err
    assert f"report: error: {path}: " in err and message in err and "Traceback" not in err
    assert not (tmp_path / "out" / "tracking.png").exists()


def test_report_reads_a_truncated_file_with_a_warning(analytic_file, tmp_path, capsys):
    data = analytic_file.read_bytes()
    path = write(tmp_path, "cut.mcap", data[: int(len(data) * 0.7)])
    assert report.main([str(path), "--output", str(tmp_path / "out"), "--allow-partial"]) == 0
    err = capsys.readouterr().err
    assert "report: warning:" in err and "truncated" in err and "cut.mcap" in err
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["truncated"] is True


def test_report_goes_on_after_a_bad_file(analytic_file, tmp_path, capsys):
    bad = write(tmp_path, "bad.mcap", b"not a recording at all")
    assert report.main([str(bad), str(analytic_file), "--output", str(tmp_path / "out")]) == 1
    captured = capsys.readouterr()
    assert "1 of 2 recording(s) could not be read" in captured.err
    assert (tmp_path / "out" / "analytic" / "tracking.png").is_file()


def test_report_usage_errors(analytic_file):
    with pytest.raises(SystemExit) as info:
        report.main([str(analytic_file), "--label", "a", "--label", "b"])
    assert info.value.code == 2


def test_report_console_script_prints_no_traceback(tmp_path):
    path = write(tmp_path, "junk.mcap", b"\x89MCAP0\r\n" + b"\xff" * 64)
    env = dict(os.environ, PYTHONPATH=str(REPO))
    proc = subprocess.run([sys.executable, "-m", "circhyd_ros.cli.report", str(path), "--output",
                           str(tmp_path / "out")], capture_output=True, text=True, env=env, cwd=tmp_path,
                          timeout=120)
    assert proc.returncode == 1
    assert "junk.mcap" in proc.stderr and "Traceback" not in proc.stderr


def test_run_figures_from_a_recording_and_from_series(analytic_file, analytic, tmp_path):
    written = run_figures(analytic_file, tmp_path / "a")
    assert set(written) == {"tracking", "adaptation"} and all(p.is_file() for p in written.values())
    written = run_figures({k: analytic[k] for k in ("time", "reference", "angle")}, tmp_path / "b")
    assert set(written) == {"tracking"}
