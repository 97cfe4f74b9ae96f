"""Offline re-evaluation: deterministic, equal to the closed loop on its own recording, both readers."""
from __future__ import annotations

import json

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.bag.writer import McapBagWriter
from circhyd_ros.cli import reevaluate as cli
from circhyd_ros.core.closed_loop import ExperimentConfig, simulate

from .conftest import plain_equal, read_with_mcap, read_with_rclpy, to_plain

NS = "/run"
TRUTH_FIELDS = ("stamp_sec", "stamp_nanosec", "angle")


def write_recording(path, result, resends: int = 0) -> None:
    """``result`` written as the graph's topics (what a recorded lock-step run holds); with
    ``resends``, sample 0 and its answer as often again before sample 1 (a lock-step start that
    re-sent sample 0 until the loop answered it)."""
    T = result.config.timing.sample_period
    with McapBagWriter(path, chunk_size=32 * 1024) as w:
        m = w.add_topic(f"{NS}/measured_joint_states", "sensor_msgs/msg/JointState")
        c = w.add_topic(f"{NS}/valve_command", "std_msgs/msg/Float64")
        g = w.add_topic(f"{NS}/plant/ground_truth", "std_msgs/msg/Float64MultiArray")
        layout = MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(TRUTH_FIELDS), size=3, stride=3)])
        for k in range(len(result["time"])):
            ns = int(round(k * T * 1e9))
            stamp = Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
            lt = 5_000_000_000 + ns
            measured = serialize_message(JointState(header=Header(stamp=stamp), name=["hip"],
                                                    position=[float(result["measured_angle"][k])]))
            w.write(m, measured, lt)
            w.write(g, serialize_message(Float64MultiArray(layout=layout, data=[
                float(stamp.sec), float(stamp.nanosec), float(result["angle"][k])])), lt + 1)
            command = serialize_message(Float64(data=float(result["command"][k])))
            w.write(c, command, lt + 100_000)
            for j in range(1, resends + 1 if k == 0 else 1):
                w.write(m, measured, lt + j * 200_000)
                w.write(c, command, lt + j * 200_000 + 100_000)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A simulated run written as the graph's topics (what a recorded lock-step run holds)."""
    result = simulate(ExperimentConfig(duration=1.5))
    path = tmp_path_factory.mktemp("rec") / "run.mcap"
    write_recording(path, result)
    return path, result


def test_same_parameters_reproduce_the_recorded_commands(recording):
    path, sim = recording
    result, reader = cli.reevaluate(path, [])
    assert np.array_equal(result.command, sim["command"])           # bit for bit
    assert result.angle_source == f"{NS}/plant/ground_truth" and np.array_equal(result.angle, sim["angle"])
    assert result.metrics["command_difference_max_v"] == 0.0
    assert result.metrics["reevaluated"] == result.metrics["recorded"]
    for key in ("rms_error_deg", "max_abs_error_deg", "rms_u_v", "chattering_v_per_step"):
        assert result.metrics["reevaluated"][key] == pytest.approx(sim.metrics[key], rel=1e-12, abs=1e-15)


def test_a_resent_sample_0_and_its_answers_count_once(recording, tmp_path):
    _, sim = recording
    path = tmp_path / "resent.mcap"
    write_recording(path, sim, resends=3)
    result, _ = cli.reevaluate(path, [])
    assert np.array_equal(result.command, sim["command"])            # stepped once per sample
    assert result.metrics["command_difference_max_v"] == 0.0           # the recorded answers matched by order
    assert result.metrics["reevaluated"] == result.metrics["recorded"]


def test_cli_writes_new_commands_beside_the_old_ones(recording, tmp_path, capsys):
    path, sim = recording
    params = tmp_path / "retuned.yaml"
    params.write_text("controller:\n  ros__parameters:\n    law: pid\n")
    outs = []
    for run in ("a", "b"):
        out = tmp_path / run
        assert cli.main([str(path), "--params-file", str(params), "--output", str(out)]) == 0
        outs.append(out)
    assert "wrote" in capsys.readouterr().out
    m1, m2 = (json.loads((o / "metrics.json").read_text()) for o in outs)
    m1.pop("output_recording"), m2.pop("output_recording")
    assert m1 == m2                                                  # deterministic
    assert m1["controller"] == "pid" and m1["samples"] == len(sim["time"]) and m1["open_loop"] is True
    assert m1["command_difference_rms_v"] > 0 and set(m1["reevaluated"]) == set(m1["recorded"])
    new = outs[0] / "run.mcap"
    reader = BagReader(new)
    counts = reader.message_counts()
    n = len(sim["time"])
    assert counts[f"{NS}/valve_command"] == counts[f"{NS}/reevaluated/valve_command"] == n
    assert counts[f"{NS}/reevaluated/controller/diagnostics"] == n and counts[f"{NS}/measured_joint_states"] == n
    a, b = read_with_mcap(new), read_with_rclpy(new)
    assert len(a) == len(b) == sum(counts.values())
    for x, y in zip(a, b):
        assert x[:3] == y[:3] and plain_equal(to_plain(x[3]), to_plain(y[3]))
    cmds = [m[3].data for m in b if m[0] == f"{NS}/reevaluated/valve_command"]
    result, _ = cli.reevaluate(path, [params])
    assert cmds == list(result.command)
    diag = next(m[3] for m in b if m[0] == f"{NS}/reevaluated/controller/diagnostics")
    assert diag.layout.dim[0].label.split(",") == list(cli.DIAGNOSTIC_FIELDS)


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert cli.main([str(tmp_path / "missing.mcap"), "--output", str(tmp_path / "o")]) == 1
    assert "does not exist" in capsys.readouterr().err
    empty = tmp_path / "empty.mcap"
    with McapBagWriter(empty) as w:
        w.add_topic("/x", "std_msgs/msg/Float64")
    assert cli.main([str(empty), "--output", str(tmp_path / "o")]) == 2
    assert "no measured_joint_states" in capsys.readouterr().err
