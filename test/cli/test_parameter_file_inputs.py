"""Parameter files that are not parameter files, through every CLI that reads them: one line,
exit 2, at once (issue 15, item 8). The reader itself is tested in test/core/test_config_files.py."""
from __future__ import annotations

import time

import pytest

from circhyd_ros.cli import reevaluate, run_experiment
from circhyd_ros.core.config_files import MAX_PARAMETER_FILE_BYTES

BAD = {
    "oversized": ("controller:\n  ros__parameters:\n    reference:\n      sines_amplitudes_deg: ["
                  + ", ".join(["1.0"] * 200_000) + "]\n", f"more than the {MAX_PARAMETER_FILE_BYTES}"),
    "not yaml": ("foo: [\n", "is not readable YAML: "),
    "alias": ("/**:\n  ros__parameters:\n    timing: &t {sample_period: 0.001}\n    x: *t\n", "aliases"),
    "not a mapping": ("just text\n", "top level must map node names"),
}


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    assert run_experiment.main(["--duration", "0.2", "--output", str(out), "--quiet"]) == 0
    return out / "run.mcap"


@pytest.mark.parametrize("kind", BAD)
@pytest.mark.parametrize("tool", ["run_experiment", "reevaluate"])
def test_bad_parameter_file_is_one_line_and_exit_2(tmp_path, capsys, recording, tool, kind):
    content, reason = BAD[kind]
    path = tmp_path / "bad.yaml"
    path.write_text(content)
    capsys.readouterr()
    started = time.perf_counter()
    if tool == "run_experiment":
        code = run_experiment.main(["--params-file", str(path), "--duration", "0.1", "--quiet"])
    else:
        code = reevaluate.main([str(recording), "--params-file", str(path), "--output", str(tmp_path / "out")])
    assert code == 2
    assert time.perf_counter() - started < 1.0
    err = capsys.readouterr().err
    prefix = "circhyd run" if tool == "run_experiment" else tool
    assert err.count("\n") == 1 and err.startswith(f"{prefix}: parameter file {path}") and reason in err, err
