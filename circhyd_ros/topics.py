"""Topic and service names and message layouts of the circhyd_ros graph (pure: no rclpy).

The ROS nodes (:mod:`circhyd_ros.ros.interfaces`, which adds the QoS profiles and message
helpers), the recorder and the rclpy-free report reader all take the names from here.
"""
from __future__ import annotations

import re

#: Elements of ``controller/diagnostics``: the row the control step builds, defined there.
from .core.control.step import DIAGNOSTIC_FIELDS  # noqa: F401

MEASURED_JOINT_STATES = "measured_joint_states"
JOINT_STATES = "joint_states"
VALVE_COMMAND = "valve_command"
REFERENCE = "reference"
CONTROLLER_DIAGNOSTICS = "controller/diagnostics"
GROUND_TRUTH = "plant/ground_truth"
#: Absolute (the ROS convention): every node's DiagnosticArray, whatever its namespace.
DIAGNOSTICS = "/diagnostics"
CLOCK = "/clock"
RESET_SERVICE = "controller/reset"

#: The 1 kHz topics of the loop.
LOOP_TOPICS = (MEASURED_JOINT_STATES, JOINT_STATES, VALVE_COMMAND, REFERENCE, CONTROLLER_DIAGNOSTICS, GROUND_TRUTH)
#: The loop topics that flow while the controller is inactive (0 V on valve_command); reference and
#: controller/diagnostics start at its activation.
DISARMED_TOPICS = (MEASURED_JOINT_STATES, JOINT_STATES, VALVE_COMMAND, GROUND_TRUTH)

#: Elements of ``plant/ground_truth``: the stamp of the sample, the true state at it (rad, rad/s,
#: rad/s^2, Pa, Pa, N*m, m, V) and the A/D reading published on measured_joint_states (rad).
GROUND_TRUTH_FIELDS = ("stamp_sec", "stamp_nanosec", "angle", "velocity", "acceleration", "pressure_1",
                       "pressure_2", "load_torque", "spool_position", "applied_command", "measured_angle")


def normalize_namespace(namespace: str | None) -> str:
    """``'left_hip'``, ``'/left_hip/'`` -> ``'/left_hip'``; None, ``''``, ``'/'`` -> ``''`` (none).

    ValueError for a name ROS does not accept (a namespace holds ``[A-Za-z0-9_/]``, no ``//``,
    and no part starts with a digit)."""
    ns = (namespace or "").strip().strip("/")
    if not ns:
        return ""
    if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*", ns):
        raise ValueError(f"invalid namespace {namespace!r}: parts of letters, digits and '_', "
                         "not starting with a digit, separated by '/'")
    return "/" + ns
