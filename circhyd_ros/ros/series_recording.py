"""A pure-core run written as the recording the ROS graph would have made.

``run_experiment --engine core --output DIR`` and the comparison write ``DIR/run.mcap`` through
:func:`write_series_recording`: the same topics, types, QoS, stamps (sample k at k * T, as in
lock-step) and message layouts as the nodes publish (see :mod:`circhyd_ros.ros.interfaces`), so
that ``report``, ``reevaluate``, ``replay``, Foxglove or PlotJuggler treat both engines alike.
"""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from ..bag import qos as qos_yaml
from ..bag.writer import McapBagWriter, RecordingSummary
from ..core.closed_loop import ExperimentConfig, SimulationResult
from ..core.params import DEFAULT_JOINT_NAME
from . import interfaces as names
from .recorder_node import RUN_FILE  # noqa: F401  (re-exported for run_experiment)



def run_custom_data(config: ExperimentConfig, engine: str) -> dict[str, str]:
    """What identifies a run, for the recording's rosbag2 ``custom_data`` (read by ``report``)."""
    return {"controller": config.law, "payload_kg": repr(config.plant.payload_mass_kg),
            "valve_limit": repr(config.plant.valve_limit), "duration_s": repr(config.duration),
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
        diag_msg = names.labelled_message(names.DIAGNOSTIC_FIELDS)
        truth_msg = names.labelled_message(names.GROUND_TRUTH_FIELDS)
        diag_columns = [series[f] for f in names.DIAGNOSTIC_FIELDS[2:]]
        truth_columns = [series[f] for f in names.GROUND_TRUTH_FIELDS[2:]]
        joint = JointState(name=[joint_name])
        command = Float64()
        for k in range(len(series["time"])):
            t_ns = k * period_ns
            stamp = names.ns_to_stamp(t_ns)
            joint.header.stamp = stamp
            joint.position, joint.velocity, joint.effort = [float(series["measured_angle"][k])], [], []
            bag.write(measured_ch, serialize_message(joint), t_ns)
            truth_values = [stamp.sec, stamp.nanosec] + [float(c[k]) for c in truth_columns]
            bag.write(truth_ch, serialize_message(names.fill(truth_msg, truth_values)), t_ns)
            joint.position = [float(series["x1"][k])]
            joint.velocity = [float(series["x2"][k])]
            joint.effort = [float(series["x3"][k])]
            bag.write(estimate_ch, serialize_message(joint), t_ns)
            command.data = float(series["command"][k])
            bag.write(command_ch, serialize_message(command), t_ns)
            joint.position = [float(series["reference"][k])]
            joint.velocity = [float(series["reference_velocity"][k])]
            joint.effort = [float(series["reference_acceleration"][k])]
            bag.write(reference_ch, serialize_message(joint), t_ns)
            diag_values = [stamp.sec, stamp.nanosec] + [float(c[k]) for c in diag_columns]
            bag.write(diag_ch, serialize_message(names.fill(diag_msg, diag_values)), t_ns)
        summary = bag.close()
    return summary
