"""``report`` on what a rig records: measured_joint_states, joint_states and valve_command, no
reference and no ground truth.  It says which metrics it cannot compute and why, computes the
rest, and the tracking metrics too when given the controller's parameter file.

The recordings are a run_experiment recording with topics left out, so the metrics of the same
samples with the reference recorded are the oracle.
"""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.bag.writer import McapBagWriter
from circhyd_ros.cli import report, run_experiment
from circhyd_ros.report.series import COMMAND_KEYS, ESTIMATE_KEYS, TRACKING_KEYS

RIG_TOPICS = ("/measured_joint_states", "/joint_states", "/valve_command")


def _keep_only(source: Path, target: Path, topics) -> Path:
    """``source`` with only ``topics``, messages and QoS as recorded."""
    reader = BagReader(source)
    with McapBagWriter(target) as w:
        ids = {ch.topic: w.add_topic(ch.topic, ch.type, ch.offered_qos_profiles)
               for ch in reader.channels.values() if ch.topic in topics}
        for m in reader.messages(set(ids)):
            w.write(ids[m.topic], m.data, m.log_time, m.publish_time)
    return target


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    out = tmp_path_factory.mktemp("rig")
    assert run_experiment.main(["--duration", "3", "--output", str(out / "run"), "--quiet"]) == 0
    full = out / "run" / "run.mcap"
    rig = _keep_only(full, out / "rig.mcap", RIG_TOPICS)
    with_reference = _keep_only(full, out / "with_reference.mcap", (*RIG_TOPICS, "/reference"))
    return rig, with_reference


def _report(path: Path, out: Path, *extra: str) -> dict:
    assert report.main([str(path), "--output", str(out), *extra]) == 0
    return json.loads((out / "metrics.json").read_text())


def _params(tmp_path: Path, **reference) -> Path:
    path = tmp_path / "controller.yaml"
    lines = "".join(f"      {k}: {v}\n" for k, v in reference.items())
    path.write_text(f"controller:\n  ros__parameters:\n    reference:\n{lines}")
    return path


def test_a_rig_recording_gets_what_can_be_computed_and_why_not_the_rest(recordings, tmp_path, capsys):
    rig, with_reference = recordings
    m = _report(rig, tmp_path / "rig")
    out = capsys.readouterr().out
    oracle = _report(with_reference, tmp_path / "oracle")
    assert set(m["not_computed"]) == set(TRACKING_KEYS)
    assert all("no reference recorded" in why and "--reference-params" in why for why in m["not_computed"].values())
    assert not any(k in m for k in TRACKING_KEYS)
    for key in COMMAND_KEYS:      # the same commands on the same samples: the same figures
        assert m[key] == pytest.approx(oracle[key], rel=1e-12, abs=1e-15), key
    for key in ESTIMATE_KEYS:
        assert 0.0 < m[key] < 1.0 and m[key] == pytest.approx(oracle[key], rel=1e-12), key
    assert m["angle_source"] == "measured_angle" and m["window_start_s"] == oracle["window_start_s"]
    assert "not computed (max |e|, RMS e, IAE): no reference recorded" in out and "RMS u" in out
    assert not (tmp_path / "rig" / "tracking.png").exists()


def test_the_controllers_parameter_file_gives_the_tracking_metrics(recordings, tmp_path):
    rig, with_reference = recordings
    oracle = _report(with_reference, tmp_path / "oracle")
    given = _report(rig, tmp_path / "given", "--reference-params",
                    str(_params(tmp_path, kind="sine", amplitude_deg=20.0, frequency_hz=0.25)))
    assert given["not_computed"] == {}
    for key in (*TRACKING_KEYS, *COMMAND_KEYS):
        assert given[key] == pytest.approx(oracle[key], rel=1e-9, abs=1e-12), key
    assert (tmp_path / "given" / "tracking.png").is_file()
    other = _report(rig, tmp_path / "other", "--reference-params", str(_params(tmp_path, amplitude_deg=10.0)))
    assert other["rms_error_deg"] > 100 * oracle["rms_error_deg"]      # the file's reference is the one used


@pytest.mark.parametrize("content, says", [("controller:\n  ros__parameters:\n    reference:\n      kind: wave\n",
                                            "kind"), (None, "--reference-params")])
def test_an_unusable_reference_file_is_one_line_and_status_2(recordings, tmp_path, capsys, content, says):
    path = tmp_path / "p.yaml"
    if content is not None:
        path.write_text(content)
    assert report.main([str(recordings[0]), "--output", str(tmp_path), "--reference-params", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err and "Traceback" not in err, err
