"""run_experiment: options, outputs and errors (pure-core engine)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from circhyd_ros.cli.run_experiment import MAX_DURATION, main
from circhyd_ros.core.closed_loop import simulate
from circhyd_ros.ros.node_params import experiment_from_files

REQUIRED = ("max_abs_error_deg", "rms_error_deg", "rms_u_v", "max_abs_u_v", "saturation_fraction",
            "chattering_v_per_step", "phi_hat_final", "controller", "payload_kg", "duration_s")


def test_writes_metrics_equal_to_the_core_run(tmp_path, capsys):
    rc = main(["--controller", "asmc", "--payload-kg", "10", "--duration", "2", "--seed", "7",
               "--output", str(tmp_path), "--quiet"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "max |e|" in out and "asmc" in out
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for key in REQUIRED:
        assert key in metrics
    assert metrics["controller"] == "asmc" and metrics["payload_kg"] == 10.0 and metrics["duration_s"] == 2.0
    assert len(metrics["phi_hat_final"]) == 3
    expected = simulate(experiment_from_files([], duration=2.0, law="asmc", payload_kg=10.0, seed=7)).metrics
    assert metrics["max_abs_error_deg"] == pytest.approx(expected["max_abs_error_deg"], rel=1e-12)
    series = np.load(tmp_path / "timeseries.npz")
    assert series["command"].shape == (2000,)


def test_seed_changes_the_noise(tmp_path):
    a = simulate(experiment_from_files([], duration=0.5, seed=1))
    b = simulate(experiment_from_files([], duration=0.5, seed=2))
    assert not np.array_equal(a["measured_angle"], b["measured_angle"])


def test_params_file_is_applied(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text("controller:\n  ros__parameters:\n    law: pid\n    pid: {kp: 3.0}\n")
    config = experiment_from_files([f])
    assert config.law == "pid" and config.controller_params.kp == 3.0


@pytest.mark.parametrize("content, message", [
    ("controller:\n  ros__parameters:\n    pid: {kpp: 3.0}\n", "unknown parameter"),
    ("controller:\n  ros__parameters:\n    pid: {kp: -3.0}\n", "kp"),
    ("controller:\n  ros__parameters:\n    pid: {kp: fast}\n", "kp must be a number"),
    ("{[ not yaml", "not readable YAML"),
])
def test_bad_params_file_is_a_clear_error(tmp_path, capsys, content, message):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    assert main(["--params-file", str(f), "--duration", "0.1", "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_missing_params_file(capsys):
    assert main(["--params-file", "/nonexistent/x.yaml", "--quiet"]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("argv", [["--duration", "-1"], ["--duration", "nan"], ["--payload-kg", "-2"],
                                  ["--realtime"], ["--controller", "lqr"], ["--duration", "abc"],
                                  ["--engine", "ros", "--plant-model", "reduced"]])
def test_bad_options_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1 and err.startswith("circhyd run: ")


@pytest.mark.parametrize("duration", ["1e9", "3600.001", "inf"])
def test_duration_beyond_the_cap_is_refused_before_anything_is_allocated(duration, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--duration", duration, "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"in (0, {MAX_DURATION:g}]" in err


@pytest.mark.parametrize("duration", ["1e-9", "0.0004"])
def test_duration_shorter_than_one_sample_is_one_line(duration, capsys):
    assert main(["--duration", duration, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err == f"circhyd run: --duration {float(duration):g} s is shorter than one sample (0.001 s)\n"


def test_one_sample_is_enough(capsys):
    assert main(["--duration", "0.001", "--quiet"]) == 0
    assert "(1 samples in" in capsys.readouterr().out


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["--duration", "0.1", "--output", str(blocker / "sub"), "--quiet"]) == 1
    assert "cannot write" in capsys.readouterr().err


def test_output_holds_a_recording_equal_to_the_run(tmp_path):
    """DIR/run.mcap holds every sample of every loop topic, decoded equal to the run's series."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from circhyd_ros.bag import BagReader

    assert main(["--duration", "0.5", "--output", str(tmp_path), "--quiet"]) == 0
    reader = BagReader(tmp_path / "run.mcap")
    counts = reader.message_counts()
    for topic in ("/measured_joint_states", "/joint_states", "/valve_command", "/reference",
                  "/controller/diagnostics", "/plant/ground_truth"):
        assert counts[topic] == 500, topic
    series = np.load(tmp_path / "timeseries.npz")
    commands = [deserialize_message(m.data, Float64).data for m in reader.messages(["/valve_command"])]
    assert commands == list(series["command"])
    estimates = [deserialize_message(m.data, JointState) for m in reader.messages(["/joint_states"])]
    assert [e.effort[0] for e in estimates] == list(series["x3"])
    assert [e.header.stamp.nanosec for e in estimates[:3]] == [0, 1_000_000, 2_000_000]
    assert reader.rosbag2_metadata is not None


def test_ros_engine_gives_each_node_its_own_parameters_from_the_files(tmp_path, capfd):
    """The nodes of --engine ros read the parameter files themselves, as with ros2 run --params-file;
    the engine only adds what it decides (and arms the controller itself: autostart false). Here a
    joint name of the user's (the loop, and the run's own recorder, only connect if all of them
    got it) and node-only values."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from circhyd_ros.ros.controller_node import ControllerNode
    from circhyd_ros.ros.filter_node import AngleFilter
    from circhyd_ros.ros.graph import node_overrides
    from circhyd_ros.ros.plant_node import PlantSimulator

    f = tmp_path / "local.yaml"
    f.write_text("/**:\n  ros__parameters:\n    joint_name: left_hip\n"
                 "/**/controller:\n  ros__parameters:\n    estimate_timeout: 0.02\n    law: pid\n"
                 "/**/plant_sim:\n  ros__parameters:\n    clock_period: 0.001\n    lockstep: false\n"
                 "    plant:\n      payload_mass_kg: 3\n"
                 "/**/angle_filter:\n  ros__parameters:\n    max_missed_samples: 7\n")
    config = experiment_from_files([f], duration=0.2, law="smc", payload_kg=10.0)
    overrides = {node: {p.name: p.value for p in params}
                 for node, params in node_overrides(config, lockstep=True, params_files=[f]).items()}
    assert overrides == {"plant_sim": {"lockstep": True, "plant.payload_mass_kg": 10.0, "sensor.seed": 1},
                         "angle_filter": {"use_sim_time": True}, "controller": {"law": "smc", "use_sim_time": True, "autostart": False}}
    context = Context()
    rclpy.init(context=context, args=[])
    try:
        args = {"context": context, "use_global_arguments": False,
                "cli_args": ["--ros-args", "--params-file", str(f)]}
        ctrl = ControllerNode(parameter_overrides=[], **args)
        filt = AngleFilter(**args)
        plant = PlantSimulator(parameter_overrides=[Parameter("lockstep", value=True)], autostart=False, **args)
        assert ctrl.get_parameter("estimate_timeout").value == 0.02 and ctrl.law == "pid"
        assert filt.get_parameter("max_missed_samples").value == 7
        assert plant.get_parameter("clock_period").value == 0.001 and plant.get_parameter("lockstep").value
        assert plant.get_parameter("plant.payload_mass_kg").value == 3.0      # an integer in the file: a double
        assert {n.get_parameter("joint_name").value for n in (ctrl, filt, plant)} == {"left_hip"}
        for node in (ctrl, filt, plant):
            node.destroy_node()
    finally:
        context.try_shutdown()
    assert main(["--engine", "ros", "--duration", "0.2", "--params-file", str(f), "--quiet"]) == 0
    assert "max |e|" in capfd.readouterr().out        # (capfd: rclpy.init wants a real stderr)


def test_ros_engine_rejects_node_parameters_it_cannot_honour(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text("/**/controller:\n  ros__parameters:\n    joint_name: knee\n")
    assert main(["--engine", "ros", "--duration", "0.1", "--params-file", str(f)]) == 2
    err = capsys.readouterr().err
    assert "joint_name must be the same" in err and len(err.strip().splitlines()) == 1
    assert main(["--duration", "0.1", "--params-file", str(f), "--quiet"]) == 0     # the core has no nodes


@pytest.mark.parametrize("engine", ["core", "ros"])
@pytest.mark.parametrize("content, message", [
    ("/**/controller:\n  ros__parameters:\n    plant:\n      valve_limit: 2.0\n",
     "plant.valve_limit must be equal for plant_sim, controller (got 10.0, 2.0)"),
    ("/**/angle_filter:\n  ros__parameters:\n    timing:\n      sample_period: 0.002\n",
     "timing.sample_period must be equal for plant_sim, angle_filter, controller (got 0.001, 0.002, 0.001)"),
    ("/**/controller:\n  ros__parameters:\n    valve_limit: 2.0\n",
     "unknown parameter(s) for node controller: valve_limit"),      # the clamp is plant.valve_limit
])
def test_parameters_several_nodes_declare_must_agree(tmp_path, capsys, engine, content, message):
    f = tmp_path / "bad.yaml"
    f.write_text(content)
    assert main(["--engine", engine, "--duration", "0.1", "--params-file", str(f)]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1


def test_fast_engine_writes_the_core_runs_metrics(tmp_path, capsys):
    rc = main(["--engine", "fast", "--controller", "afsmc", "--payload-kg", "10", "--duration", "1", "--seed", "5",
               "--output", str(tmp_path), "--compression", "none", "--quiet"])
    assert rc == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["engine"] == "fast"
    expected = simulate(experiment_from_files([], duration=1.0, law="afsmc", payload_kg=10.0, seed=5)).metrics
    assert metrics["max_abs_error_deg"] == pytest.approx(expected["max_abs_error_deg"], rel=1e-9)


def test_fast_engine_refuses_the_reduced_model(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--engine", "fast", "--plant-model", "reduced", "--duration", "0.1"])
    assert exc.value.code == 2
    assert "--engine fast simulates the nonlinear plant only" in capsys.readouterr().err
