"""The parameters only the ROS nodes have, and the table of what each node declares.

The physical and control groups live in the pure core (:mod:`circhyd_ros.core.params`, each
law's in its module under :mod:`circhyd_ros.core.control`); node names, ``/diagnostics``
periods, scheduling, the lock-step start and the watchdog timeouts live here.  No rclpy: the
pure-core engine reads the same parameter files through :func:`experiment_from_files`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from ..core.closed_loop import ExperimentConfig
from ..core.config_files import load_groups
from ..core.control.registry import LAWS, parameter_groups
from ..core.params import (FilterParameters, ParameterError, ParameterGroup, PlantParameters, ReferenceParameters,
                           SensorParameters, TimingParameters, ValveLimitParameters, quantity)

DEFAULT_JOINT_NAME = "hip_joint"


def _joint_name() -> str:
    return quantity(DEFAULT_JOINT_NAME, "Joint name in the JointState messages (measured_joint_states, "
                    "joint_states, reference); messages without this joint are dropped. Read-only: changed on "
                    "one node while running, that node would drop every message of the others (the loop "
                    "stops); set it for all nodes at start-up (run_experiment --joint-name)", read_only=True)


#: Longest watchdog timeout accepted (estimate_timeout, command_timeout): with the valve held at a
#: typical command the joint drifts at most a few degrees before it is nulled (docs/faults.md).
MAX_WATCHDOG_TIMEOUT = 0.05
#: The plant's limits the controller's plausibility check is derived from (defaults of PlantParameters).
_PLANT = PlantParameters()
#: Plausibility: margin outside the end stops, and the factor on the plant's physical limits.
POSITION_MARGIN = 0.1
PLAUSIBILITY_FACTOR = 3.0


def _diagnostics_period() -> float:
    return quantity(1.0, "Period of the node's report on /diagnostics (diagnostic_msgs/DiagnosticArray: loop rate, "
                    "missed deadlines, rejected inputs by reason, watchdog state); 0 = no report", "s",
                    0.0, 3600.0, read_only=True)


def _realtime_priority() -> int:
    return quantity(0, "Real-time scheduling of the node's process: SCHED_FIFO at this priority for all its threads "
                    "(the 1 kHz timers, the executor, DDS), applied at start-up; 0 = the normal scheduler. Needs "
                    "CAP_SYS_NICE or an rtprio limit (limits.conf); if refused, a warning and normal scheduling",
                    "", 0, 99, read_only=True)


#: Filter and controller: the longest run of missed samples bridged before re-initialising.
DEFAULT_MAX_MISSED_SAMPLES = 5


def _max_missed_samples(bridged: str, jump: str, restart: str) -> int:
    return quantity(
        DEFAULT_MAX_MISSED_SAMPLES, f"Stamp checks of the input: a stamp up to this many missed samples after the "
        f"last accepted one is a gap that {bridged}; a longer jump {jump}; a stamp repeating the last (within half "
        "a sample period) or earlier than it is dropped, unless more than this many consecutive messages are "
        f"earlier (the source restarted: {restart})", "samples", 1, 1000)


@dataclass(frozen=True)
class PlantNodeParameters(ParameterGroup):
    """plant_sim's own parameters (declared without prefix; the pure core ignores them)."""

    joint_name: str = _joint_name()
    lockstep: bool = quantity(
        False, "Lock-step simulated time: advance one sample only when the command answering the last one "
        "has arrived, apply it at sample time + timing.computation_delay and publish /clock (the other nodes "
        "then use use_sim_time). false: wall-clock timer, command applied from its measured arrival",
        read_only=True)
    lockstep_timeout: float = quantity(
        1.0, "Lock-step: wall time to wait for the command answering a sample before proceeding with the "
        "valve at null (each timeout is counted and logged)", "s", 1.0e-3, 3600.0)
    clock_period: float = quantity(
        0.01, "Lock-step: simulated time between two /clock messages, rounded to whole samples (up to "
        "timing.sample_period: every sample). Each /clock costs every use_sim_time node a message and a "
        "Python callback, which at every sample slows the lock-step graph markedly (benchmarks/"
        "bench_graph.py prints both); the nodes' now() steps by this much, the loop itself runs on the "
        "message stamps", "s", 0.0, 1.0)
    diagnostics_period: float = _diagnostics_period()
    invalid_command_policy: str = quantity(
        "hold", "What a non-finite valve command (NaN, +-inf) is replaced by: hold = the last valid command, "
        "null = 0 V; either way it is counted and does not feed the command watchdog, so a stream of them "
        "nulls the valve after command_timeout", choices=("hold", "null"))
    command_timeout: float = quantity(
        0.01, "Real time: with no valid valve command for this long the valve goes to null (0 V) until "
        "commands return (counted, reported on /diagnostics); checked on a thread of its own, not the "
        f"executor's; at most {MAX_WATCHDOG_TIMEOUT:g} s, the drift bound of docs/faults.md", "s", 1.0e-3,
        MAX_WATCHDOG_TIMEOUT)
    command_resume_samples: int = quantity(
        3, "Real time: after the command watchdog tripped, the valve stays at null until valid commands have "
        "answered this many consecutive samples, so that a straggler of a dead controller (a command "
        "delivered late, or a burst of queued ones within one sample) does not move it; 1 = the first valid "
        "command resumes", "", 1, 1000)
    multiple_writers_policy: str = quantity(
        "null", "With more than one valve_command writer matched and more than one of them writing: null = "
        "valve at null (0 V) until only one writes (default: the plant cannot tell which writer is the "
        "controller), report = commands obeyed; ERROR on /diagnostics either way", choices=("null", "report"))
    realtime_priority: int = _realtime_priority()


@dataclass(frozen=True)
class FilterNodeParameters(ParameterGroup):
    """angle_filter's own parameters (declared without prefix)."""

    joint_name: str = _joint_name()
    max_missed_samples: int = _max_missed_samples(
        "is bridged (the missed readings interpolated linearly, the estimator advanced once per sample)",
        "re-initialises the estimator", "the estimator is re-initialised")
    position_min: float = quantity(
        -math.pi, "Plausibility check: a reading below this angle is not a joint angle (a faulty sensor or "
        "message) and is dropped (rejected.out_of_range); by default the sensor's own range", "rad",
        -2 * math.pi, 0.0)
    position_max: float = quantity(
        math.pi, "Plausibility check: a reading above this angle is dropped (rejected.out_of_range)", "rad",
        0.0, 2 * math.pi)
    diagnostics_period: float = _diagnostics_period()
    realtime_priority: int = _realtime_priority()

    def cross_field_problems(self) -> list[str]:
        return [] if self.position_min < self.position_max else ["position_min must be below position_max"]


@dataclass(frozen=True)
class ControllerNodeParameters(ParameterGroup):
    """controller's own parameters (declared without prefix): the law, the lifecycle start and the watchdog.

    Its output clamp is ``plant.valve_limit`` (:class:`ValveLimitParameters`), not a parameter of its own.
    """

    law: str = quantity("afsmc", "Control law: " + ", ".join(cls.summary for cls in LAWS.values()),
                        choices=tuple(LAWS))
    autostart: bool = quantity(
        True, "Lifecycle: configure and activate at start-up, so that the node controls at once (ros2 run, "
        "run_experiment); false: it starts unconfigured and publishes nothing until `ros2 lifecycle set "
        "<node> configure` (then 0 V on valve_command at every estimate, disarmed) and `activate` "
        "(controlling); docs/protocol.md, Lifecycle", read_only=True)
    joint_name: str = _joint_name()
    estimate_timeout: float = quantity(
        0.005, "Watchdog: with no valid joint_states for this long the controller publishes 0 V on "
        "valve_command (again every half timeout; the check timer restarts at every estimate, so it only runs "
        "once they stop) until estimates return, then resumes with the law's "
        "sample-to-sample memory cleared (phi_hat kept). Measured on the steady clock, or on sim time when "
        "use_sim_time is true at start-up (lock-step: never trips while the plant waits for commands); at most "
        f"{MAX_WATCHDOG_TIMEOUT:g} s, the drift bound of docs/faults.md", "s", 1.0e-3, MAX_WATCHDOG_TIMEOUT,
        read_only=True)
    resume_ramp_time: float = quantity(
        0.05, "Re-engagement after the estimate watchdog tripped: the published command is the law's output "
        "scaled from 0 to 1 linearly over this time (estimate stamps) from the first estimate back, so that a "
        "tracking error grown during the outage is not answered by a step; 0 = no ramp", "s", 0.0, 5.0)
    max_missed_samples: int = _max_missed_samples(
        "the law treats as consecutive samples (the reference still follows the stamp)",
        "first clears the law's sample-to-sample memory (phi_hat kept)",
        "the reference restarts from that stamp and the law is reset, phi_hat included")
    position_min: float = quantity(
        round(_PLANT.end_stop_min - POSITION_MARGIN, 4), "Plausibility: an estimate x1 below this is not the "
        "joint's (default: plant.end_stop_min of PlantParameters() minus 0.1 rad) and is dropped "
        "(rejected.implausible)", "rad", -2 * math.pi, 0.0)
    position_max: float = quantity(
        round(_PLANT.end_stop_max + POSITION_MARGIN, 4), "Plausibility: an estimate x1 above this is dropped "
        "(default: plant.end_stop_max plus 0.1 rad)", "rad", 0.0, 2 * math.pi)
    velocity_limit: float = quantity(
        round(PLAUSIBILITY_FACTOR * _PLANT.no_load_velocity, 1), "Plausibility: an estimate |x2| above this is "
        "dropped (rejected.implausible); default 3 x the no-load velocity at full valve of (4)/(5), "
        "K_q0 K_v u_max / (A_1 R), of PlantParameters()", "rad/s", 1.0e-3, 1.0e5)
    acceleration_limit: float = quantity(
        round(PLAUSIBILITY_FACTOR * _PLANT.stall_acceleration, 0), "Plausibility: an estimate |x3| above this is "
        "dropped (rejected.implausible); default 3 x P_s A_1 R / J_l of PlantParameters() (full supply pressure "
        "on the ram, no payload)", "rad/s^2", 1.0e-3, 1.0e7)
    stamp_tolerance: float = quantity(
        1.0, "An estimate stamped further than this from the node's clock (sim time under use_sim_time, "
        "which lags the stamps by up to plant_sim's clock_period: keep it above that) is dropped "
        "(rejected.stamp_implausible), so that a far-future or far-past stamp cannot take over the "
        "stamp sequence", "s", 1.0e-2, 60.0)
    diagnostics_period: float = _diagnostics_period()
    realtime_priority: int = _realtime_priority()

    def cross_field_problems(self) -> list[str]:
        return [] if self.position_min < self.position_max else ["position_min must be below position_max"]

    def implausibility(self, x1: float, x2: float, x3: float) -> str | None:
        """Why the estimate (x1, x2, x3) cannot be the joint's, or None."""
        if not self.position_min <= x1 <= self.position_max:
            return f"x1 = {x1!r} rad outside [position_min, position_max] = [{self.position_min:g}, {self.position_max:g}]"
        if abs(x2) > self.velocity_limit:
            return f"|x2| = {abs(x2)!r} rad/s above velocity_limit {self.velocity_limit:g}"
        if abs(x3) > self.acceleration_limit:
            return f"|x3| = {abs(x3)!r} rad/s^2 above acceleration_limit {self.acceleration_limit:g}"
        return None


# The parameter groups each node declares, by ROS parameter prefix ("" = no prefix).
# The ROS nodes, the parameter files and the pure-core engine all read this one table.
NODE_PARAMETER_GROUPS: dict[str, dict[str, type[ParameterGroup]]] = {
    "plant_sim": {"": PlantNodeParameters, "timing": TimingParameters, "plant": PlantParameters,
                  "sensor": SensorParameters},
    "angle_filter": {"": FilterNodeParameters, "timing": TimingParameters, "filter": FilterParameters},
    "controller": {"": ControllerNodeParameters, "timing": TimingParameters, "plant": ValveLimitParameters,
                   "reference": ReferenceParameters, **parameter_groups()},
}

#: The nodes of the control loop, in the order of the signal path.
NODES = tuple(NODE_PARAMETER_GROUPS)


def load_node_groups(paths: list[str | Path], node: str) -> dict[str, ParameterGroup]:
    """The validated groups (by prefix) ``node`` gets from parameter files, defaults where unset."""
    return load_groups(paths, node, NODE_PARAMETER_GROUPS[node])


def shared_parameter_problems(groups: dict[str, dict[str, ParameterGroup]]) -> list[str]:
    """Parameters several nodes declare (``timing.*``, ``plant.valve_limit``) set to different values.

    ``groups``: each node's groups by prefix, as :func:`load_node_groups` returns them.
    """
    seen: dict[str, dict[str, object]] = {}
    for node, by_prefix in groups.items():
        for prefix, group in by_prefix.items():
            if prefix:
                for name, value in group.as_dict().items():
                    seen.setdefault(f"{prefix}.{name}", {})[node] = value
    return [f"{name} must be equal for {', '.join(values)} (got {', '.join(map(repr, values.values()))}): "
            "set it under /** in the parameter file"
            for name, values in seen.items() if len(set(map(repr, values.values()))) > 1]


def experiment_from_files(paths: list[str | Path], *, duration: float = 40.0, law: str | None = None,
                          payload_kg: float | None = None, seed: int | None = None,
                          plant_model: str = "nonlinear") -> ExperimentConfig:
    """An ExperimentConfig from parameter files plus the command line's overrides."""
    groups = {node: load_node_groups(paths, node) for node in NODES}
    problems = shared_parameter_problems(groups)
    if problems:
        raise ParameterError("; ".join(problems))
    plant_groups, filter_groups, controller_groups = (groups[n] for n in NODES)
    plant = plant_groups["plant"]
    if payload_kg is not None:
        plant = plant.updated({"payload_mass_kg": float(payload_kg)})
    sensor = plant_groups["sensor"]
    if seed is not None:
        sensor = sensor.updated({"seed": int(seed)})
    controllers = {k: v for k, v in controller_groups.items() if k in LAWS}
    return ExperimentConfig(
        law=law or controller_groups[""].law, duration=duration, plant=plant, timing=plant_groups["timing"],
        sensor=sensor, filter=filter_groups["filter"], reference=controller_groups["reference"],
        controllers=controllers, plant_model=plant_model)
