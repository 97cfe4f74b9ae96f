"""The loop comes back after a fault, in real time: filter SIGSTOPped, controller SIGKILLed and restarted.

plant_sim, angle_filter and controller run as three processes; the test records
``plant/ground_truth`` and the controller's published ``reference`` (what it commands: after a
start or a fault the reference is joined where the joint is, docs/faults.md) and takes
|angle - reference| at equal stamps.  Goal (issue 15): under 1 deg from 1 s after the input returns
(the first reference stamped after the fault) for the :data:`WINDOW` s after that.

Besides the goal, what the rejoin guarantees: the first reference after the fault starts where
the joint is, the published reference steps only to where the joint is, and the joint is never
jerked back (its speed stays below :data:`MAX_SPEED_DEG_S`; a restart without the rejoin swings
it at about 1000 deg/s, the filter stop's first reference without it is 10-30 deg off the joint).
On the shared 2-core machine a loaded moment trips the watchdogs and re-initialises the filter
in steady tracking too (seen: 72 times in 10 s, and 1400 deg/s from its estimates' transients),
so all of it must hold in at least one of :data:`ATTEMPTS` attempts (each a fresh graph in its
own namespace; every attempt's figures are in the failure message).
"""
from __future__ import annotations

import math
import signal
import struct
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from circhyd_ros.ros import interfaces as names
from test.ros.test_ros_faults import READER_QOS, Graph, spin_until

pytestmark = pytest.mark.ros

ATTEMPTS = 3
GOAL_DEG = 1.0               # |angle - reference| ...
SETTLE = 1.0                 # ... from this many s after the input returned ...
WINDOW = 3.0                 # ... for this many s
JOIN_DEG = 1.5               # the first reference after the fault: within this of the joint (rejoin_threshold 1 deg)
STEP_DEG = 0.2               # a larger step of the published reference from one sample to the next ...
MAX_SPEED_DEG_S = 300.0      # the joint's peak speed after the fault (theta_d's is 31 deg/s, a blend's below 90)
WARMUP_SAMPLES = 2500        # references before the fault (2.5 s of tracking)
STOP_FOR = 1.5               # s the filter is stopped


@dataclass
class Attempt:
    """One attempt's figures (deg; s)."""
    steady_max: float
    joined: float            # |first reference after the fault - angle at its stamp|
    stepped_off: float       # the largest |reference - angle| after a step above STEP_DEG (0: none)
    peak_speed: float        # deg/s, the joint's, after the fault
    after_settle: float      # max |angle - reference| in [back + SETTLE, back + SETTLE + WINDOW)
    samples: int

    @property
    def met(self) -> bool:
        return (self.after_settle < GOAL_DEG and self.joined < JOIN_DEG and self.stepped_off < JOIN_DEG
                and self.peak_speed < MAX_SPEED_DEG_S)


class Recorder:
    """Ground truth and reference of one attempt's namespace, raw."""

    def __init__(self, ros, namespace: str):
        self.node = ros.add(lambda **kw: Node("recovery_probe", **kw), namespace=namespace)
        self.truth: list[bytes] = []
        self.reference: list[bytes] = []
        self.node.create_subscription(Float64MultiArray, names.GROUND_TRUTH, self.truth.append, READER_QOS, raw=True)
        self.node.create_subscription(JointState, names.REFERENCE, self.reference.append, READER_QOS, raw=True)

    def references(self) -> dict[int, float]:
        out = {}
        for data in self.reference:
            msg = deserialize_message(data, JointState)
            out[names.stamp_to_ns(msg.header.stamp)] = msg.position[0]
        return out

    def rows(self) -> dict[int, dict[str, float]]:
        out = {}
        for data in self.truth:
            row = names.decode_labelled(deserialize_message(data, Float64MultiArray))
            out[int(row["stamp_sec"]) * 1_000_000_000 + int(row["stamp_nanosec"])] = row
        return out

    def last_truth_stamp(self) -> int:
        if not self.truth:
            return 0
        row = names.decode_labelled(deserialize_message(self.truth[-1], Float64MultiArray))
        return int(row["stamp_sec"]) * 1_000_000_000 + int(row["stamp_nanosec"])


def _stamp(data: bytes) -> int:
    """The header stamp (ns) of a serialized JointState (CDR: 4-byte encapsulation, then the stamp)."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def _first_stamp_after(reference: list[bytes], wall_ns: int, start: int = 0) -> int | None:
    return next((s for s in map(_stamp, reference[start:]) if s > wall_ns), None)


def _measure(rec: Recorder, fault_ns: int, back_ns: int) -> Attempt:
    refs, rows = rec.references(), rec.rows()
    angles = {s: row["angle"] for s, row in rows.items()}
    common = sorted(set(refs) & set(angles))
    err = {s: abs(math.degrees(angles[s] - refs[s])) for s in common}
    steady = max((e for s, e in err.items() if fault_ns - 1_000_000_000 <= s < fault_ns), default=math.nan)
    first = min(s for s in refs if s >= back_ns)
    joined = abs(math.degrees(refs[first] - angles[first])) if first in angles else math.nan
    after = sorted(s for s in refs if s >= back_ns)
    stepped = [b for a, b in zip(after, after[1:])
               if b - a == 1_000_000 and abs(math.degrees(refs[b] - refs[a])) > STEP_DEG]
    stepped_off = max((err.get(b, math.inf) for b in stepped), default=0.0)
    speed = max(abs(math.degrees(row["velocity"])) for s, row in rows.items() if s >= fault_ns)
    lo, hi = back_ns + int(SETTLE * 1e9), back_ns + int((SETTLE + WINDOW) * 1e9)
    window = [e for s, e in err.items() if lo <= s < hi]
    assert len(window) > 0.5 * WINDOW * 1000, f"only {len(window)} samples with a reference in the window"
    return Attempt(steady, joined, stepped_off, speed, max(window), len(window))


def _attempt(ros, tmp_path: Path, k: int, fault: str) -> Attempt:
    ns = f"{ros.namespace}_{k}"
    graph = Graph(ros, tmp_path / f"attempt{k}")
    graph.ns = ns
    graph.tmp.mkdir(parents=True, exist_ok=True)
    rec = Recorder(ros, ns)
    try:
        for role in ("controller", "filter", "plant"):
            graph.start(role)
        assert spin_until(ros, lambda: len(rec.reference) > WARMUP_SAMPLES or not graph.alive(), 60.0), \
            f"{len(rec.reference)} references within 60 s"
        assert graph.alive(), {r: graph.output(r)[-2000:] for r in graph.procs}
        fault_ns = time.time_ns()
        seen = len(rec.reference)
        if fault == "filter_stop":
            graph.procs["filter"].send_signal(signal.SIGSTOP)
            try:
                ros.spin_for(STOP_FOR)
            finally:
                graph.procs["filter"].send_signal(signal.SIGCONT)
            since = time.time_ns()
        else:
            graph.kill("controller")
            since = time.time_ns()
            graph.start("controller")
        assert spin_until(ros, lambda: _first_stamp_after(rec.reference, since, seen) is not None, 30.0), \
            "the loop did not answer again within 30 s"
        back = _first_stamp_after(rec.reference, since, seen)
        end = back + int((SETTLE + WINDOW + 0.2) * 1e9)
        assert spin_until(ros, lambda: rec.last_truth_stamp() > end, 30.0)
        for role in ("controller", "filter", "plant"):
            graph.stop(role)
        return _measure(rec, fault_ns, back)
    finally:
        graph.close()


@pytest.mark.parametrize("fault", ["filter_stop", "controller_kill"])
def test_the_loop_is_back_under_1_deg_within_1_s_of_the_input_returning(ros, tmp_path, fault):
    attempts: list[Attempt] = []
    for k in range(ATTEMPTS):
        attempts.append(_attempt(ros, tmp_path, k, fault))
        if attempts[-1].met:
            break
    assert attempts[-1].met, (
        f"{fault}: in none of {len(attempts)} attempts joined within {JOIN_DEG} deg of the joint, no step away "
        f"from it, the joint below {MAX_SPEED_DEG_S} deg/s and under {GOAL_DEG} deg from {SETTLE} s after the "
        f"input returned: {attempts}")
