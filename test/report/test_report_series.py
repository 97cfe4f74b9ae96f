"""series_from_recording and recording_metrics on synthetic recordings with known values."""
import math

import numpy as np
import pytest

from circhyd_ros.core.params import PlantParameters
from circhyd_ros.report.series import (PartialRecordingError, RecordingError, recording_metrics,
                                       series_from_recording)

DEG = 180.0 / math.pi
# analytic_series(): e = offset + wobble sin(2 pi t) (4 w = 2 pi), u = 2 sin(pi t / 2); window t >= 2 s of 4 s
OFFSET, WOBBLE = 0.01, 0.02


def test_metrics_match_closed_form(analytic_file):
    m = recording_metrics(series_from_recording(analytic_file))
    assert m["window_start_s"] == pytest.approx(2.0)
    assert m["samples"] == 2000 and m["samples_missing"] == 0
    assert m["angle_source"] == "angle"
    assert m["max_abs_error_deg"] == pytest.approx((OFFSET + WOBBLE) * DEG, rel=1e-9)
    assert m["rms_error_deg"] == pytest.approx(math.sqrt(OFFSET ** 2 + WOBBLE ** 2 / 2) * DEG, rel=1e-9)
    assert m["rms_u_v"] == pytest.approx(math.sqrt(2.0), rel=1e-9)
    assert m["max_abs_u_v"] == pytest.approx(2.0, rel=1e-9)
    # total variation of 2 sin(pi t / 2) from t = 2 (0 V) through t = 3 (-2 V) to t = 3.999, over 1999 steps
    assert m["chattering_v_per_step"] == pytest.approx((4.0 - 2.0 * math.sin(math.pi * 0.0005)) / 1999, rel=1e-9)
    assert m["saturation_fraction"] == 0.0
    assert m["phi_hat_final"] == pytest.approx([1e-6 + 1e-7 * 3.999, 0.3, 5e-4])
    assert m["controller"] == "afsmc"           # from the run metadata
    assert m["duration_s"] == pytest.approx(4.0)


@pytest.fixture
def positive_error(make_recording, series_factory):
    """e = 0.03 + 0.02 sin(2 pi t) > 0: IAE = 0.03 rad x 2 s."""
    return make_recording("positive.mcap", series_factory(offset=0.03, wobble=0.02))


def test_iae_closed_form(positive_error):
    m = recording_metrics(series_from_recording(positive_error))
    assert m["iae_deg_s"] == pytest.approx(0.03 * 2.0 * DEG, rel=1e-9)
    assert m["max_abs_error_deg"] == pytest.approx(0.05 * DEG, rel=1e-9)


def test_saturation_fraction_against_a_lower_limit(analytic_file):
    # |2 sin| >= 1.5 V on a fraction 1 - (2 / pi) asin(0.75) of a period
    m = recording_metrics(series_from_recording(analytic_file), valve_limit_v=1.5)
    assert m["saturation_fraction"] == pytest.approx(1.0 - 2.0 / math.pi * math.asin(0.75), abs=2e-3)
    assert m["valve_limit_v"] == 1.5


def test_window_start_override(analytic_file):
    m = recording_metrics(series_from_recording(analytic_file), window_start=3.0)
    assert m["samples"] == 1000 and m["window_start_s"] == 3.0


def test_round_trip_of_a_simulated_run(tmp_path, make_recording):
    from circhyd_ros.core.closed_loop import SERIES, ExperimentConfig, simulate

    result = simulate(ExperimentConfig(law="afsmc", duration=2.0))
    path = make_recording("sim.mcap", result.series)
    rec = series_from_recording(path)
    assert set(SERIES) <= set(rec)
    for name in SERIES:
        np.testing.assert_allclose(rec[name], result.series[name], rtol=0, atol=1e-12, err_msg=name)
    assert not rec.truncated and rec.notes == [] and rec.namespace == ""
    m = recording_metrics(rec)
    for key in ("max_abs_error_deg", "rms_error_deg", "iae_deg_s", "rms_u_v", "saturation_fraction",
                "chattering_v_per_step", "samples", "window_start_s"):
        assert m[key] == pytest.approx(result.metrics[key], rel=1e-12), key
    assert m["phi_hat_final"] == pytest.approx(result.metrics["phi_hat_final"])
    assert m["k_fs_final"] == pytest.approx(result.metrics["k_fs_final"])


def test_namespace_wall_clock_stamps_and_lost_messages(short, make_recording):
    origin = 1_700_000_000_000_000_000
    path = make_recording("ns.mcap", short, namespace="/left_hip", origin_ns=origin,
                          skip={"plant/ground_truth": [600, 601], "controller/diagnostics": [800]})
    rec = series_from_recording(path)
    assert rec.namespace == "/left_hip"
    assert rec["time"][0] == 0.0 and rec["time"][-1] == pytest.approx(0.999)
    assert rec["stamp_ns"][0] == origin
    assert np.isnan(rec["angle"][600]) and not rec.present["plant/ground_truth"][601]
    assert np.isnan(rec["phi_hat_1"][800]) and rec["x1"][800] == pytest.approx(short["x1"][800])
    m = recording_metrics(rec)
    assert m["samples_missing"] == 3 and m["samples"] == 497
    assert series_from_recording(path, namespace="left_hip").namespace == "/left_hip"
    with pytest.raises(RecordingError, match=r"ns\.mcap.*namespace '/right_hip'"):
        series_from_recording(path, namespace="/right_hip")


def test_two_namespaces_need_a_choice(tmp_path, schemas):
    from mcap_ros2.writer import Writer
    path = tmp_path / "two.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        js = w.register_msgdef("sensor_msgs/msg/JointState", schemas["sensor_msgs/msg/JointState"])
        for ns in ("/left_hip", "/right_hip"):
            for k in range(3):
                w.write_message(f"{ns}/measured_joint_states", js,
                                {"header": {"stamp": {"sec": 0, "nanosec": k * 1_000_000}, "frame_id": ""},
                                 "name": ["j"], "position": [0.1 * k], "velocity": [], "effort": []},
                                log_time=k)
        w.finish()
    with pytest.raises(RecordingError, match="several namespaces.*left_hip.*right_hip"):
        series_from_recording(path)
    rec = series_from_recording(path, namespace="/right_hip")
    np.testing.assert_allclose(rec["measured_angle"], [0.0, 0.1, 0.2])
    with pytest.raises(RecordingError, match="no reference"):
        recording_metrics(rec)


def test_valve_command_without_diagnostics(short, make_recording):
    topics = ("measured_joint_states", "joint_states", "valve_command", "reference", "plant/ground_truth")
    rec = series_from_recording(make_recording("nodiag.mcap", short, topics=topics))
    assert rec.sources["command"] == "valve_command"
    np.testing.assert_allclose(rec["command"], short["command"])
    assert "phi_hat_1" not in rec and any("log time" in n for n in rec.notes)
    m = recording_metrics(rec)
    u = short["command"][short["time"] >= 0.5]
    assert m["rms_u_v"] == pytest.approx(np.sqrt(np.mean(u ** 2)), rel=1e-12) and "phi_hat_final" not in m


def test_measured_angle_and_diagnostics_reference_fallbacks(short, make_recording):
    topics = ("measured_joint_states", "controller/diagnostics")
    rec = series_from_recording(make_recording("measured.mcap", short, topics=topics))
    assert rec.sources["reference"] == "controller/diagnostics"
    m = recording_metrics(rec)
    assert m["angle_source"] == "measured_angle"
    window = short["time"] >= 0.5
    e = (short["reference"] - short["measured_angle"])[window]
    assert m["max_abs_error_deg"] == pytest.approx(np.max(np.abs(e)) * DEG, rel=1e-12)


def test_unlabelled_layouts_are_read_positionally(short, make_recording):
    rec = series_from_recording(make_recording("unlabelled.mcap", short, labelled=False))
    np.testing.assert_allclose(rec["angle"], short["angle"])
    np.testing.assert_allclose(rec["phi_hat_2"], short["phi_hat_2"])


def test_run_metadata_valve_limit(short, make_recording):
    path = make_recording("meta.mcap", short, metadata={"circhyd_ros": {"plant.valve_limit": "1.5", "law": "pid"}})
    rec = series_from_recording(path)
    assert rec.run == {"plant.valve_limit": 1.5, "law": "pid"} and rec.valve_limit == 1.5
    u = short["command"][short["time"] >= 0.5]
    assert recording_metrics(rec)["saturation_fraction"] == pytest.approx(np.mean(np.abs(u) >= 1.5))


def test_bag_directory(analytic_file, tmp_path):
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(analytic_file.read_bytes())
    assert len(series_from_recording(bag)["time"]) == 4000


def test_only_the_recorded_plant_valve_limit_counts(short, make_recording):
    """Other spellings are not read: without plant.valve_limit the parameter's default holds."""
    path = make_recording("other.mcap", short, metadata={"circhyd_ros": {"valve_limit": "1.5"}})
    assert series_from_recording(path).valve_limit == PlantParameters().valve_limit


def test_truncated_file_is_refused_unless_partial_allowed(analytic_file, tmp_path):
    data = analytic_file.read_bytes()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(PartialRecordingError, match=rf"cut\.mcap: truncated: reading stopped at byte \d+ of "
                                                    rf"{len(data) // 2}"):
        series_from_recording(path)
    rec = series_from_recording(path, allow_partial=True)
    assert rec.truncated and rec.damage
    assert any("truncated" in note and "cut.mcap" in note for note in rec.notes)
    assert 0 < len(rec["time"]) < 4000
    np.testing.assert_allclose(rec["reference"], np.asarray(series_from_recording(analytic_file)["reference"])
                               [: len(rec["time"])])


@pytest.mark.parametrize("content, message", [
    (b"", "empty file"),
    (b"\x00garbage" * 100, "not an MCAP file"),
    (b"\x89MCAP0\r\n", "truncated: reading stopped at byte 8 of 8"),     # magic only
    (b"\x89MCAP0\r\n\x01\xff\xff\xff\xff\xff\xff\xff\x7f", "truncated: reading stopped at byte 8 of 17"),
    (b"\x89MCAP0", "truncated"),
])
def test_unusable_files(tmp_path, content, message):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=message) as info:
        series_from_recording(path)
    assert "bad.mcap" in str(info.value)
    assert isinstance(info.value, ValueError)


def test_missing_file(tmp_path):
    with pytest.raises(RecordingError, match=r"nothing\.mcap: no such file"):
        series_from_recording(tmp_path / "nothing.mcap")


def test_rosbag2_file_without_circhyd_topics(rosbag2_bag):
    path = rosbag2_bag
    with pytest.raises(RecordingError, match="no circhyd_ros topics.*/parameter_events"):
        series_from_recording(path)


def test_reevaluated_commands(short, make_recording):
    other = {k: (v * 0.5 if k in ("command", "phi_hat_1") else v) for k, v in short.items()}
    path = make_recording("reeval.mcap", short, namespace="/left_hip", reevaluated=other)
    rec = series_from_recording(path)
    assert rec.namespace == "/left_hip"
    np.testing.assert_allclose(rec["command"], short["command"])
    assert any("re-evaluated" in n for n in rec.notes)
    again = series_from_recording(path, reevaluated=True)
    np.testing.assert_allclose(again["command"], 0.5 * short["command"])
    np.testing.assert_allclose(again["phi_hat_1"], 0.5 * short["phi_hat_1"])
    np.testing.assert_allclose(again["angle"], short["angle"])
    assert again.sources["command"] == "reevaluated/controller/diagnostics"
    m, m2 = recording_metrics(rec), recording_metrics(again)
    assert m2["rms_u_v"] == pytest.approx(0.5 * m["rms_u_v"]) and m2["rms_error_deg"] == m["rms_error_deg"]
    with pytest.raises(RecordingError, match="no re-evaluated commands"):
        series_from_recording(make_recording("plain.mcap", short), reevaluated=True)


def test_a_recording_written_by_the_package(tmp_path):
    """simulate -> circhyd_ros.ros.series_recording (the package's own writer) -> series_from_recording."""
    from circhyd_ros.ros import series_recording as writer
    from circhyd_ros.core.closed_loop import SERIES, ExperimentConfig, simulate

    result = simulate(ExperimentConfig(law="asmc", duration=1.0))
    path = tmp_path / "run.mcap"
    writer.write_series_recording(result, path, namespace="/left_hip")
    rec = series_from_recording(path)
    assert rec.namespace == "/left_hip" and not rec.truncated
    for name in SERIES:
        if name in rec:
            np.testing.assert_allclose(rec[name], result.series[name], rtol=0, atol=1e-12, err_msg=name)
    assert {"time", "reference", "angle", "command", "phi_hat_1", "proportional_gain", "x3"} <= set(rec)
    m = recording_metrics(rec)
    for key in ("max_abs_error_deg", "rms_error_deg", "iae_deg_s", "rms_u_v", "chattering_v_per_step"):
        assert m[key] == pytest.approx(result.metrics[key], rel=1e-12), key


def test_identical_copies_of_a_sample_are_counted_once(tmp_path, schemas):
    """A lock-step start re-sends sample 0 until the loop answers it: the copies are the same
    message, noted as such; a different message with a repeated stamp is still called out."""
    from mcap_ros2.writer import Writer
    path = tmp_path / "copies.mcap"
    with open(path, "wb") as stream:
        w = Writer(stream)
        js = w.register_msgdef("sensor_msgs/msg/JointState", schemas["sensor_msgs/msg/JointState"])
        for log_time, (k, y) in enumerate([(0, 0.0), (0, 0.0), (0, 0.0), (1, 0.1), (2, 0.2), (2, 0.25)]):
            w.write_message("/measured_joint_states", js,
                            {"header": {"stamp": {"sec": 0, "nanosec": k * 1_000_000}, "frame_id": ""},
                             "name": ["j"], "position": [y], "velocity": [], "effort": []}, log_time=log_time)
        w.finish()
    rec = series_from_recording(path)
    np.testing.assert_allclose(rec["measured_angle"], [0.0, 0.1, 0.25])
    assert any("2 identical copies of a sample" in n for n in rec.notes)
    assert any("1 messages repeat a sample stamp" in n for n in rec.notes)
