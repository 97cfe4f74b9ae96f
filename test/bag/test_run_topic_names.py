"""A ``run_experiment --engine ros`` recording names its topics as the standalone graph does."""
from __future__ import annotations

import pytest

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.cli.run_experiment import main
from circhyd_ros.topics import CLOCK, DIAGNOSTICS, LOOP_TOPICS, normalize_namespace

pytestmark = pytest.mark.ros

GLOBAL = {CLOCK, DIAGNOSTICS, "/parameter_events"}


@pytest.mark.parametrize("namespace", [None, "/left_hip"])
def test_ros_engine_recording_holds_the_standalone_topic_names(tmp_path, namespace):
    args = ["--engine", "ros", "--duration", "0.2", "--output", str(tmp_path), "--quiet"]
    assert main(args + (["--namespace", namespace] if namespace else [])) == 0
    topics = set(BagReader(tmp_path / "run.mcap").topics())
    prefix = namespace or ""
    assert topics == {f"{prefix}/{t}" for t in LOOP_TOPICS} | GLOBAL


@pytest.mark.parametrize("given, expected", [(None, ""), ("", ""), ("/", ""), ("left_hip", "/left_hip"),
                                             ("/exo/left_hip/", "/exo/left_hip")])
def test_namespace_normalized(given, expected):
    assert normalize_namespace(given) == expected


@pytest.mark.parametrize("bad", ["1hip", "left hip", "a//b", "hip-1", "~x"])
def test_invalid_namespace_is_one_line_and_exit_2(bad, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--engine", "ros", "--namespace", bad])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert err.startswith("circhyd run: --namespace: invalid namespace")
