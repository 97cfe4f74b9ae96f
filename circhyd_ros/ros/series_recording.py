"""A pure-core run written as the recording the ROS graph would have made.

``run_experiment --engine core --output DIR`` and the comparison write ``DIR/run.mcap`` through
:func:`write_series_recording`: the same topics, types, QoS, stamps (sample k at k * T, as in
lock-step) and message layouts as the nodes publish (see :mod:`circhyd_ros.ros.interfaces`),
encoded by the nodes' own :mod:`circhyd_ros.ros.cdr` codecs, so that ``report``, ``reevaluate``,
``replay``, Foxglove or PlotJuggler treat both engines alike.
"""
from __future__ import annotations

from pathlib import Path

from ..bag import qos as qos_yaml
from ..bag.writer import McapBagWriter, RecordingSummary
from ..core.closed_loop import ExperimentConfig, SimulationResult
from .node_params import DEFAULT_JOINT_NAME
from . import cdr
from . import interfaces as names
from .recorder_node import RUN_FILE  # noqa: F401  (re-exported for run_experiment)


def run_custom_data(config: ExperimentConfig, engine: str) -> dict[str, str]:
    """What identifies a run, for the recording's rosbag2 ``custom_data`` (read by ``report``)."""
    return {"controller": config.law, "payload_kg": repr(config.plant.payload_mass_kg),
            "plant.valve_limit": repr(config.plant.valve_limit), "duration_s": repr(config.duration),
            "sample_period": repr(config.timing.sample_period), "engine": engine}


def write_series_recording(result: SimulationResult, path: str | Path, *, namespace: str = "",
                           joint_name: str = DEFAULT_JOINT_NAME, compression: str = "zstd") -> RecordingSummary:
    """Write ``result`` to the MCAP file ``path``; log_time = publish_time = the sample stamp."""
    series = result.series
    ns = namespace.rstrip("/")
    offered = [qos_yaml.from_rclpy(names.LOOP_QOS)]
    period_ns = names.period_ns(result.config.timing.sample_period)
    custom_data = run_custom_data(result.config, "core")
    with McapBagWriter(path, compression=compression, custom_data=custom_data) as bag:
        def topic(name: str, type_name: str) -> int:
            return bag.add_topic(f"{ns}/{name}", type_name, offered)

        measured_ch = topic(names.MEASURED_JOINT_STATES, "sensor_msgs/msg/JointState")
        estimate_ch = topic(names.JOINT_STATES, "sensor_msgs/msg/JointState")
        command_ch = topic(names.VALVE_COMMAND, "std_msgs/msg/Float64")
        reference_ch = topic(names.REFERENCE, "sensor_msgs/msg/JointState")
        diag_ch = topic(names.CONTROLLER_DIAGNOSTICS, "std_msgs/msg/Float64MultiArray")
        truth_ch = topic(names.GROUND_TRUTH, "std_msgs/msg/Float64MultiArray")
        measured = cdr.JointStateCodec([joint_name], ("position",))
        joint = cdr.JointStateCodec([joint_name], cdr.ARRAYS)           # estimates and reference
        diag = cdr.LabelledArrayCodec(names.DIAGNOSTIC_FIELDS)
        truth = cdr.LabelledArrayCodec(names.GROUND_TRUTH_FIELDS)
        columns = {"measured": ["measured_angle"], "estimate": ["x1", "x2", "x3"],
                   "reference": ["reference", "reference_velocity", "reference_acceleration"],
                   "command": ["command"], "diagnostics": names.DIAGNOSTIC_FIELDS[2:],
                   "truth": names.GROUND_TRUTH_FIELDS[2:]}
        arrays = {key: [series[name] for name in names_] for key, names_ in columns.items()}
        for k in range(len(series["time"])):
            t_ns = k * period_ns
            sec, nanosec = divmod(t_ns, 1_000_000_000)
            row = {key: tuple(float(a[k]) for a in cols) for key, cols in arrays.items()}
            bag.write(measured_ch, measured.pack(sec, nanosec, "", row["measured"]), t_ns)
            bag.write(truth_ch, truth.pack((sec, nanosec, *row["truth"])), t_ns)
            bag.write(estimate_ch, joint.pack(sec, nanosec, "", row["estimate"]), t_ns)
            bag.write(command_ch, cdr.encode_float64(row["command"][0]), t_ns)
            bag.write(reference_ch, joint.pack(sec, nanosec, "", row["reference"]), t_ns)
            bag.write(diag_ch, diag.pack((sec, nanosec, *row["diagnostics"])), t_ns)
        summary = bag.close()
    return summary
