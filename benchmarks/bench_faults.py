#!/usr/bin/env python3
"""Fault-injection campaign on the real-time graph: per fault, the worst joint excursion and recovery.

plant_sim, angle_filter and controller run as three processes (``python -m``, as deployed) in a
fresh namespace for every repetition; this process records ``plant/ground_truth`` and the
controller's ``reference`` and injects one fault (see :data:`FAULTS`).  Per repetition it prints
the worst |angle - reference| before (steady), during and after the fault, the time from the
input's return to the last sample at 1 deg or more and to the last sample above the steady max
|e| (x1.1), the share of samples at 1 deg or more from 1 s after the return (a late excursion of
a loaded machine or a lasting one), the peak |angle| and whether the valve was nulled (0 V
applied) during the fault.
Prints, never asserts.

Run: ``./tools/env.sh python benchmarks/bench_faults.py [--repeat 3] [--faults a,b] [--json out.json]``
(ROS_AUTOMATIC_DISCOVERY_RANGE is forced to LOCALHOST; ROS_DOMAIN_ID is kept if set, else random).
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import random
import signal
import struct
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64, Float64MultiArray  # noqa: E402

from circhyd_ros.core.params import PlantParameters, ReferenceParameters  # noqa: E402
from circhyd_ros.core.reference import trajectory_from_params  # noqa: E402
from circhyd_ros.ros import interfaces as names  # noqa: E402
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME  # noqa: E402
from circhyd_ros.ros.runtime import make_executor, spin_for  # noqa: E402

MODULES = {"plant": "circhyd_ros.ros.plant_node", "filter": "circhyd_ros.ros.filter_node",
           "controller": "circhyd_ros.ros.controller_node"}
DEG = math.pi / 180.0
PERIOD_NS = 1_000_000
READER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
ONE_DEG = 1.0
STEADY_MARGIN = 1.1              # "back to steady": |e| at most 1.1 x the steady max |e|
Y2038_NS = 2_145_916_800 * 1_000_000_000      # 2038-01-01T00:00:00Z
SLICE = 0.02
BRIDGE_NS = 50_000_000           # a gap in the published reference up to this is interpolated


@dataclass
class Result:
    """One repetition of one fault (angles in deg, times in s; None: did not get back in the window)."""
    fault: str
    repetition: int
    steady_max_deg: float
    worst_deg: float
    peak_angle_deg: float
    under_1deg_s: float | None
    back_to_steady_s: float | None
    valve_nulled: bool
    samples: int
    note: str = ""
    above_1deg_share: float = math.nan     # % of the samples from 1 s after the input returned at 1 deg or more


class Campaign:
    """The benchmark's rclpy side: ground truth and reference recorders, the rogue publishers."""

    def __init__(self, context: Context, namespace: str):
        self.node = Node("fault_bench", namespace=namespace, context=context)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)
        self.truth: list[bytes] = []
        self.reference: list[bytes] = []
        self.restarts: list[int] = []      # wall times (ns) of controller kills: a new process answers after them
        self.node.create_subscription(Float64MultiArray, names.GROUND_TRUTH, self.truth.append, READER_QOS, raw=True)
        self.node.create_subscription(JointState, names.REFERENCE, self.reference.append, READER_QOS, raw=True)

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while (left := deadline - time.monotonic()) > 0:
            spin_for(self.executor, min(SLICE, left))

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() >= deadline:
                return False
            spin_for(self.executor, SLICE)
        return True

    def flood(self, msg_type, topic: str, message: Callable[[int], object], rate_hz: float, seconds: float) -> None:
        """A rogue publisher on ``topic`` sends ``message(i)`` at ``rate_hz`` for ``seconds`` from a
        thread while this thread spins; it exists only meanwhile (the plant counts matched writers)."""
        publisher = self.node.create_publisher(msg_type, topic, names.LOOP_QOS)
        stop = threading.Event()

        def run() -> None:
            period, t0, i = 1.0 / rate_hz, time.monotonic(), 0
            while not stop.is_set() and time.monotonic() - t0 < seconds:
                publisher.publish(message(i))
                i += 1
                time.sleep(max(0.0, t0 + i * period - time.monotonic()))
        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        try:
            while thread.is_alive():
                spin_for(self.executor, SLICE)
        finally:
            stop.set()
            thread.join(2.0)
            self.node.destroy_publisher(publisher)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def joint_state(stamp_ns: int, value: float) -> JointState:
    msg = JointState(name=[DEFAULT_JOINT_NAME], position=[value], velocity=[value], effort=[value])
    msg.header.stamp = names.ns_to_stamp(stamp_ns)
    return msg


class Graph:
    """The three node processes of one repetition; :meth:`close` SIGKILLs whatever still runs."""

    def __init__(self, namespace: str, logs: Path):
        self.ns = namespace
        self.logs = logs
        self.procs: dict[str, subprocess.Popen] = {}
        self.env = dict(os.environ, PYTHONUNBUFFERED="1",
                        PYTHONPATH=os.pathsep.join([str(REPO_ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))

    def start(self, role: str) -> None:
        log = self.logs / f"{role}.{time.monotonic_ns()}.log"
        with open(log, "w") as out:
            self.procs[role] = subprocess.Popen(
                [sys.executable, "-m", MODULES[role], "--ros-args", "-r", f"__ns:={self.ns}",
                 "-p", f"qos_overrides.{self.ns}/{names.GROUND_TRUTH}.publisher.depth:=1000"],
                cwd=REPO_ROOT, env=self.env, stdout=out, stderr=subprocess.STDOUT, start_new_session=True)

    def signal(self, role: str, sig: int) -> None:
        self.procs[role].send_signal(sig)

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs.values())

    def close(self) -> None:
        for proc in self.procs.values():          # SIGCONT first: a stopped process ignores SIGINT
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.send_signal(signal.SIGINT)
        for proc in self.procs.values():
            try:
                proc.wait(10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.procs.clear()


BUSY: list[subprocess.Popen] = []         # load-burst processes, killed at exit whatever happens


def cpu_burst(camp: Campaign, seconds: float) -> None:
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"], start_new_session=True)
             for _ in range(os.cpu_count() or 2)]
    BUSY.extend(procs)
    try:
        camp.spin(seconds)
    finally:
        for p in procs:
            p.kill()
            p.wait()
            BUSY.remove(p)


def rogue_writer(camp: Campaign, graph: Graph) -> int:
    camp.flood(Float64, names.VALVE_COMMAND, lambda i: Float64(data=10.0), 2000.0, 1.0)
    return time.time_ns()


def implausible(camp: Campaign, graph: Graph) -> int:
    camp.flood(JointState, names.JOINT_STATES, lambda i: joint_state(time.time_ns(), 1e300), 1000.0, 1.0)
    return time.time_ns()


def far_future(camp: Campaign, graph: Graph) -> int:
    camp.flood(JointState, names.JOINT_STATES, lambda i: joint_state(Y2038_NS + i * PERIOD_NS, 0.0), 1000.0, 0.1)
    return time.time_ns()


def stop_for(role: str, seconds: float) -> Callable[[Campaign, Graph], int]:
    def fault(camp: Campaign, graph: Graph) -> int:
        graph.signal(role, signal.SIGSTOP)
        try:
            camp.spin(seconds)
        finally:
            graph.signal(role, signal.SIGCONT)
        return time.time_ns()
    return fault


def stamp_of(data: bytes) -> int:
    """The header stamp (ns) of a serialized JointState (CDR: 4-byte encapsulation, then the stamp)."""
    sec, nanosec = struct.unpack_from("<iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def controller_kill(camp: Campaign, graph: Graph) -> int:
    graph.procs["controller"].kill()
    graph.procs["controller"].wait(10)
    killed = time.time_ns()
    camp.restarts.append(killed)
    graph.start("controller")
    seen = [len(camp.reference)]

    def answered() -> bool:                # the input returns with the new controller's first answer
        new = camp.reference[seen[0]:]
        seen[0] += len(new)
        return any(stamp_of(d) > killed for d in new)
    camp.spin_until(answered, 30.0)
    return time.time_ns()


def load_burst(camp: Campaign, graph: Graph) -> int:
    cpu_burst(camp, 3.0)
    return time.time_ns()


#: name -> (description, fault): the fault returns the wall time (ns) at which its input returned.
FAULTS: dict[str, tuple[str, Callable[[Campaign, Graph], int]]] = {
    "rogue_writer": ("second valve_command writer, +10 V at 2 kHz for 1 s", rogue_writer),
    "implausible": ("joint_states of 1e300 (x1, x2, x3) at 1 kHz for 1 s", implausible),
    "far_future": ("joint_states stamped in 2038 for 0.1 s, then normal", far_future),
    "plant_stall": ("plant SIGSTOP 0.5 s + SIGCONT", stop_for("plant", 0.5)),
    "controller_kill": ("controller SIGKILL + restart", controller_kill),
    "filter_stop": ("filter SIGSTOP 2 s + SIGCONT", stop_for("filter", 2.0)),
    "load_burst": ("busy processes on every core for 3 s", load_burst),
}


def reference_at(trajectory, stamp_ns: int, origin_ns: int) -> float:
    """The angle the controller tracks at ``stamp_ns`` with time origin ``origin_ns`` (its k * Ts)."""
    return trajectory.sample(round((stamp_ns - origin_ns) / PERIOD_NS) * PERIOD_NS * 1e-9).angle


def time_origin(trajectory, published: list[tuple[int, float, float]]) -> int | None:
    """The controller's time origin (ns) from its published (stamp, angle, velocity): the origin,
    within one period of the default sine before a sample, at which theta_d gives that sample
    (tried from the last sample back: a sample in a rejoin blend fits none)."""
    period = round(1.0 / ReferenceParameters().frequency_hz / (PERIOD_NS * 1e-9))
    for stamp, angle, velocity in published[::-max(1, len(published) // 20)]:
        for j in range(period):
            r = trajectory.sample(j * PERIOD_NS * 1e-9)
            if abs(r.angle - angle) < 1e-9 and abs(r.velocity - velocity) < 1e-7:
                return stamp - j * PERIOD_NS
    return None


def tracking_errors(truth: list[bytes], reference: list[bytes], restarts: list[int] = ()
                    ) -> tuple[list[int], list[float], list[float], list[float]]:
    """Stamps, |angle - reference| (deg), |angle| (deg) and applied command per ground-truth sample.

    The reference is the controller's at the same stamp (what it commanded: theta_d, or its blend
    from where the joint was after a start or a fault); where it published none, interpolated
    between its references before and after if they are at most ``BRIDGE_NS`` apart (an estimate
    the loaded filter skipped), else (it was down) theta_d on the time origin of the controller
    process that ran then (``restarts``: the wall times of controller kills; a new process's
    stamps come after them)."""
    trajectory = trajectory_from_params(ReferenceParameters())
    by_stamp: dict[int, float] = {}
    bounds = sorted(restarts)
    segments: list[list[tuple[int, float, float]]] = [[] for _ in range(len(bounds) + 1)]
    for data in reference:
        msg = deserialize_message(data, JointState)
        stamp = names.stamp_to_ns(msg.header.stamp)
        by_stamp[stamp] = msg.position[0]
        segments[bisect.bisect_right(bounds, stamp)].append((stamp, msg.position[0], msg.velocity[0]))
    origins = [time_origin(trajectory, seg) for seg in segments]
    published = sorted(by_stamp)
    stamps, errors, angles, commands = [], [], [], []
    for data in truth:
        row = names.decode_labelled(deserialize_message(data, Float64MultiArray))
        stamp = int(row["stamp_sec"]) * 1_000_000_000 + int(row["stamp_nanosec"])
        ref = by_stamp.get(stamp)
        if ref is None:                    # between two published ones close by: interpolated
            i = bisect.bisect_left(published, stamp)
            if 0 < i < len(published) and published[i] - published[i - 1] <= BRIDGE_NS:
                a, b = published[i - 1], published[i]
                ref = by_stamp[a] + (by_stamp[b] - by_stamp[a]) * (stamp - a) / (b - a)
        if ref is None:
            origin = origins[bisect.bisect_right(bounds, stamp)]
            origin = origin if origin is not None else next((o for o in origins if o is not None), stamp)
            ref = reference_at(trajectory, stamp, origin)
        stamps.append(stamp)
        errors.append(abs(row["angle"] - ref) / DEG)
        angles.append(abs(row["angle"]) / DEG)
        commands.append(row["applied_command"])
    return stamps, errors, angles, commands


def last_above(stamps: list[int], errors: list[float], start_ns: int, level: float) -> float | None:
    """Seconds from ``start_ns`` to the last sample above ``level`` (0 if none); None if the last is."""
    after = [(s, e) for s, e in zip(stamps, errors) if s >= start_ns]
    if not after or after[-1][1] > level:
        return None
    above = [s for s, e in after if e > level]
    return (above[-1] - start_ns) * 1e-9 if above else 0.0


def run_repetition(fault: str, repetition: int, args, context: Context, logs: Path) -> Result:
    ns = f"/faults_{uuid.uuid4().hex[:8]}"
    camp = Campaign(context, ns)
    graph = Graph(ns, logs)
    note = ""
    try:
        for role in ("controller", "filter", "plant"):
            graph.start(role)
        if not camp.spin_until(lambda: len(camp.reference) > 100 and len(camp.truth) > 100, args.start_timeout):
            raise RuntimeError(f"the graph did not start within {args.start_timeout:g} s "
                               f"(ground truth {len(camp.truth)}, reference {len(camp.reference)} messages)")
        camp.spin(args.warmup)
        baseline_from = time.time_ns() - int(args.baseline * 1e9)
        camp.spin(args.baseline)
        fault_start = time.time_ns()
        input_back = FAULTS[fault][1](camp, graph)
        camp.spin(args.after)
        if not graph.alive():
            note = "a node exited: " + ", ".join(r for r, p in graph.procs.items() if p.poll() is not None)
    finally:
        graph.close()
        camp.close()
    stamps, errors, angles, commands = tracking_errors(camp.truth, camp.reference, camp.restarts)
    steady = max((e for s, e in zip(stamps, errors) if baseline_from <= s < fault_start), default=math.nan)
    during = [(s, e, u) for s, e, u in zip(stamps, errors, commands) if s >= fault_start]
    peak = max((a for s, a in zip(stamps, angles) if s >= fault_start), default=math.nan)
    nulled_until = input_back + int(1e9 * args.null_window)
    settled = [e for s, e in zip(stamps, errors) if s >= input_back + 1_000_000_000]
    share = 100.0 * sum(e >= ONE_DEG for e in settled) / len(settled) if settled else math.nan
    return Result(fault, repetition, steady, max((e for _, e, _ in during), default=math.nan), peak,
                  last_above(stamps, errors, input_back, ONE_DEG),
                  last_above(stamps, errors, input_back, STEADY_MARGIN * steady),
                  any(u == 0.0 for s, _, u in during if s <= nulled_until), len(stamps), note, share)


def load_average() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg()) + f" ({os.cpu_count()} cores)"


def fmt(value: float | None, digits: int = 2) -> str:
    return "never" if value is None else ("nan" if math.isnan(value) else f"{value:.{digits}f}")


def table(results: list[Result], after: float) -> str:
    head = (f"{'fault':16} {'rep':>4} {'steady max|e| deg':>17} {'worst |e| deg':>13} {'peak |angle| deg':>16} "
            f"{'<1 deg after s':>14} {'to steady s':>11} {'valve nulled':>12} {'>=1 deg from 1 s %':>18}")
    lines = [head, "-" * len(head)]
    for fault in dict.fromkeys(r.fault for r in results):
        rows = [r for r in results if r.fault == fault]
        for r in rows:
            lines.append(f"{fault:16} {r.repetition:>4} {fmt(r.steady_max_deg):>17} {fmt(r.worst_deg):>13} "
                         f"{fmt(r.peak_angle_deg):>16} "
                         f"{fmt(r.under_1deg_s):>14} {fmt(r.back_to_steady_s):>11} "
                         f"{'yes' if r.valve_nulled else 'no':>12} {fmt(r.above_1deg_share, 1):>18}"
                         + (f"  ({r.note})" if r.note else ""))

        def worst(values: list[float | None]) -> float | None:
            return None if any(v is None for v in values) else max(values)
        lines.append(f"{fault:16} {'worst':>4} {fmt(max(r.steady_max_deg for r in rows)):>17} "
                     f"{fmt(max(r.worst_deg for r in rows)):>13} {fmt(max(r.peak_angle_deg for r in rows)):>16} "
                     f"{fmt(worst([r.under_1deg_s for r in rows])):>14} "
                     f"{fmt(worst([r.back_to_steady_s for r in rows])):>11} "
                     f"{f'{sum(r.valve_nulled for r in rows)}/{len(rows)}':>12} "
                     f"{fmt(max(r.above_1deg_share for r in rows), 1):>18}")
    stops = PlantParameters()
    lines.append(f"('never': still above the level at the end of the {after:g} s window after the input returned; "
                 f"end stops at {stops.end_stop_min / DEG:.0f} and {stops.end_stop_max / DEG:.0f} deg)")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="repetitions of each fault (default 3)")
    parser.add_argument("--faults", default=",".join(FAULTS), help="comma-separated, of: " + ", ".join(FAULTS))
    parser.add_argument("--warmup", type=float, default=3.0, help="s from the loop's start to the baseline")
    parser.add_argument("--baseline", type=float, default=2.0, help="s of steady tracking before the fault")
    parser.add_argument("--after", type=float, default=8.0, help="s observed after the input returns")
    parser.add_argument("--null-window", type=float, default=0.5,
                        help="s after the input returns still counted for 'valve nulled'")
    parser.add_argument("--start-timeout", type=float, default=60.0)
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    faults = [f.strip() for f in args.faults.split(",") if f.strip()]
    unknown = [f for f in faults if f not in FAULTS]
    if unknown or not faults or args.repeat < 1 or min(args.warmup, args.baseline, args.after) <= 0:
        print(f"bench_faults: error: faults must be some of {', '.join(FAULTS)} (got {unknown or 'none'}), "
              "--repeat >= 1 and --warmup/--baseline/--after > 0", file=sys.stderr)
        return 2
    logs = Path(tempfile.mkdtemp(prefix="circhyd_faults_"))
    print(f"bench_faults: {len(faults)} fault(s) x {args.repeat}, ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}, "
          f"logs in {logs}, load average {load_average()}", flush=True)
    for fault in faults:
        print(f"  {fault}: {FAULTS[fault][0]}")
    context = Context()
    rclpy.init(context=context, args=[])
    previous = signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    results: list[Result] = []
    try:
        for fault in faults:
            for rep in range(1, args.repeat + 1):
                results.append(run_repetition(fault, rep, args, context, logs))
                r = results[-1]
                print(f"  {fault} #{rep}: worst {fmt(r.worst_deg)} deg, under 1 deg after {fmt(r.under_1deg_s)} s",
                      flush=True)
    except KeyboardInterrupt:
        print("bench_faults: interrupted; every process it started was stopped", file=sys.stderr)
        return 130
    finally:
        for p in list(BUSY):
            p.kill()
            p.wait()
        signal.signal(signal.SIGTERM, previous)
        context.try_shutdown()
    print(f"\nload average at the end {load_average()}")
    print(table(results, args.after))
    if args.json:
        args.json.write_text(json.dumps([asdict(r) for r in results], indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
