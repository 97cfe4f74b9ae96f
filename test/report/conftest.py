"""Synthetic recordings for the report tests: MCAP files laid out as rosbag2 writes them.

Written with ``mcap_ros2.writer.Writer`` (profile ros2, ros2msg schemas, cdr messages), the
circhyd_ros topics and layouts of circhyd_ros/topics.py, labelled Float64MultiArray layouts.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from circhyd_ros.topics import CLOCK, LOOP_TOPICS
from circhyd_ros.topics import DIAGNOSTIC_FIELDS as DIAG_FIELDS
from circhyd_ros.topics import GROUND_TRUTH_FIELDS as TRUTH_FIELDS

SEP = "\n" + "=" * 80 + "\n"
TIME_DEF = "int32 sec\nuint32 nanosec\n"
HEADER_DEF = "builtin_interfaces/Time stamp\nstring frame_id\n"
JOINT_STATE_DEF = ("std_msgs/Header header\n\nstring[] name\nfloat64[] position\nfloat64[] velocity\n"
                   "float64[] effort\n" + SEP + "MSG: std_msgs/Header\n" + HEADER_DEF
                   + SEP + "MSG: builtin_interfaces/Time\n" + TIME_DEF)
FLOAT64_DEF = "float64 data\n"
MULTI_DEF = ("MultiArrayLayout  layout\nfloat64[]         data\n" + SEP + "MSG: std_msgs/MultiArrayDimension\n"
             "string label\nuint32 size\nuint32 stride\n" + SEP + "MSG: std_msgs/MultiArrayLayout\n"
             "MultiArrayDimension[] dim\nuint32 data_offset\n")
CLOCK_DEF = "builtin_interfaces/Time clock\n" + SEP + "MSG: builtin_interfaces/Time\n" + TIME_DEF

ALL_TOPICS = (*LOOP_TOPICS, CLOCK)


def _stamp(ns: int) -> dict:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def write_recording(path, series: dict, *, namespace: str = "", topics=ALL_TOPICS, origin_ns: int = 0,
                    metadata: dict | None = None, labelled: bool = True, chunk_size: int = 64 * 1024,
                    skip: dict | None = None, reevaluated: dict | None = None) -> Path:
    """Write ``series`` (closed_loop.SERIES names) as a recording; returns the path.

    ``skip`` maps a topic to sample indices whose message is left out (a lost message).
    ``reevaluated`` (series) adds <ns>/reevaluated/controller/diagnostics and .../valve_command
    as reevaluate writes them.
    """
    from mcap_ros2.writer import Writer

    path = Path(path)
    skip = {k: set(v) for k, v in (skip or {}).items()}
    n = len(series["time"])
    get = {k: np.asarray(v, dtype=float) for k, v in series.items()}

    def col(name):
        return get.get(name, np.full(n, math.nan))

    prefix = namespace.rstrip("/")
    with open(path, "wb") as stream:
        writer = Writer(stream, chunk_size=chunk_size)
        js = writer.register_msgdef("sensor_msgs/msg/JointState", JOINT_STATE_DEF)
        f64 = writer.register_msgdef("std_msgs/msg/Float64", FLOAT64_DEF)
        multi = writer.register_msgdef("std_msgs/msg/Float64MultiArray", MULTI_DEF)
        clock = writer.register_msgdef("rosgraph_msgs/msg/Clock", CLOCK_DEF)

        def layout(fields):
            if not labelled:
                return {"dim": [], "data_offset": 0}
            return {"dim": [{"label": ",".join(fields), "size": len(fields), "stride": len(fields)}],
                    "data_offset": 0}

        truth_layout, diag_layout = layout(TRUTH_FIELDS), layout(DIAG_FIELDS)
        for k in range(n):
            ns = origin_ns + int(round(float(get["time"][k]) * 1e9))
            st = _stamp(ns)
            header = {"stamp": st, "frame_id": ""}

            def put(topic, schema, msg, offset=0):
                if k in skip.get(topic, ()):
                    return
                name = topic if topic.startswith("/") else f"{prefix}/{topic}"
                writer.write_message(name, schema, msg, log_time=ns + offset, publish_time=ns + offset)

            if "/clock" in topics:
                put("/clock", clock, {"clock": st})
            if "measured_joint_states" in topics:
                put("measured_joint_states", js, {"header": header, "name": ["joint"],
                                                  "position": [col("measured_angle")[k]], "velocity": [],
                                                  "effort": []}, 1)
            if "plant/ground_truth" in topics:
                vals = [st["sec"], st["nanosec"]] + [col(f)[k] for f in TRUTH_FIELDS[2:]]
                put("plant/ground_truth", multi, {"layout": truth_layout, "data": vals}, 2)
            if "joint_states" in topics:
                put("joint_states", js, {"header": header, "name": ["joint"], "position": [col("x1")[k]],
                                         "velocity": [col("x2")[k]], "effort": [col("x3")[k]]}, 3)
            if "valve_command" in topics:
                put("valve_command", f64, {"data": col("command")[k]}, 4)
            if "reference" in topics:
                put("reference", js, {"header": header, "name": ["joint"], "position": [col("reference")[k]],
                                      "velocity": [col("reference_velocity")[k]],
                                      "effort": [col("reference_acceleration")[k]]}, 5)
            if "controller/diagnostics" in topics:
                vals = [st["sec"], st["nanosec"]] + [col(f)[k] for f in DIAG_FIELDS[2:]]
                put("controller/diagnostics", multi, {"layout": diag_layout, "data": vals}, 6)
            if reevaluated is not None:
                vals = [st["sec"], st["nanosec"]] + [float(reevaluated[f][k]) if f in reevaluated else math.nan
                                                for f in DIAG_FIELDS[2:]]
                put("reevaluated/valve_command", f64, {"data": float(reevaluated["command"][k])}, 7)
                put("reevaluated/controller/diagnostics", multi, {"layout": diag_layout, "data": vals}, 8)
        for name, data in (metadata or {}).items():
            writer.add_metadata(name, {str(a): str(b) for a, b in data.items()})
        writer.finish()
    return path


def analytic_series(duration: float = 4.0, period: float = 1e-3, amplitude: float = 0.3,
                    offset: float = 0.01, wobble: float = 0.02, omega: float = math.pi / 2) -> dict:
    """reference = A sin(w t); angle = reference - offset - wobble sin(4 w t): e = offset + wobble sin(4 w t).

    Over whole periods of the wobble: max |e| = offset + wobble, RMS e = sqrt(offset^2 + wobble^2 / 2),
    IAE = sum |e| dt (offset > wobble keeps e positive: IAE = offset * window length).
    The command is u = 2 sin(w t) V (RMS sqrt(2) V over whole periods).
    """
    n = int(round(duration / period))
    t = np.arange(n) * period
    ref = amplitude * np.sin(omega * t)
    angle = ref - offset - wobble * np.sin(4 * omega * t)
    return {
        "time": t, "reference": ref, "reference_velocity": amplitude * omega * np.cos(omega * t),
        "reference_acceleration": -amplitude * omega ** 2 * np.sin(omega * t),
        "angle": angle, "velocity": np.gradient(angle, period), "acceleration": np.zeros(n),
        "measured_angle": angle + 1e-4, "x1": angle, "x2": np.zeros(n), "x3": np.zeros(n),
        "command": 2.0 * np.sin(omega * t), "unsaturated": 2.0 * np.sin(omega * t),
        "sliding_surface": np.zeros(n), "sliding_surface_rate": np.zeros(n),
        "phi_hat_1": 1e-6 + 1e-7 * t, "phi_hat_2": 0.3 + 0 * t, "phi_hat_3": 5e-4 + 0 * t,
        "proportional_gain": 1e-3 * (1 + np.sin(t)), "equivalent": np.zeros(n), "approaching": np.zeros(n),
        "pressure_1": np.full(n, 2e6), "pressure_2": np.full(n, 1e6), "load_torque": np.zeros(n),
    }


@pytest.fixture
def make_recording(tmp_path):
    """write_recording(name, series, **options) into the test's tmp_path."""
    def make(name, series, **options):
        return write_recording(tmp_path / name, series, **options)
    return make


@pytest.fixture(scope="session")
def series_factory():
    """analytic_series(duration=, period=, amplitude=, offset=, wobble=, omega=)."""
    return analytic_series


@pytest.fixture(scope="session")
def schemas():
    """ros2msg schema texts by type name."""
    return {"sensor_msgs/msg/JointState": JOINT_STATE_DEF, "std_msgs/msg/Float64": FLOAT64_DEF,
            "std_msgs/msg/Float64MultiArray": MULTI_DEF, "rosgraph_msgs/msg/Clock": CLOCK_DEF}


@pytest.fixture(scope="session")
def analytic():
    return analytic_series()


@pytest.fixture(scope="session")
def short():
    """A 1 s analytic_series, for tests of the layout rather than of the values."""
    return analytic_series(duration=1.0)


@pytest.fixture(scope="session")
def analytic_file(tmp_path_factory, analytic):
    path = tmp_path_factory.mktemp("recordings") / "analytic.mcap"
    return write_recording(path, analytic, metadata={"circhyd_ros": {"law": "afsmc", "plant.valve_limit": "10.0",
                                                                     "payload_kg": "0.0"}})
