#!/usr/bin/env python3
"""Soak: the real-time graph and the recorder as four processes for a long time; prints, never asserts.

plant_sim, angle_filter, controller and recorder run as separate processes (``python -m``, as
deployed) in a fresh namespace for ``--seconds`` (default 600); this process only listens to
``/diagnostics`` (1 Hz) and reads /proc.  At the end it prints:

* ticks on time (tick period within 1.5 sample periods) and samples answered before the next
  tick, from the plant's final counters; tick jitter and latency p99 from its last report;
* messages lost by the recorder, per topic: for the plant's topics, samples missing between the
  first recorded one and the plant's last (a sample published as the plant process exits may
  never leave it: shown apart); for the others, what the filter / controller published (their
  final counters) minus what was recorded; plus the recorder's own queue drops; and, apart,
  what the loop itself lost (estimates the controller never received);
* watchdog trips (controller: estimates; plant: commands), rejected inputs;
* resident memory (VmRSS) of each process after a warm-up and at the end;
* the recording's size and whether it reads back whole (every chunk's CRC, footer, counts equal
  to the rosbag2 metadata).

Run: ``./tools/env.sh python benchmarks/soak.py --seconds 600`` (ROS_AUTOMATIC_DISCOVERY_RANGE is
forced to LOCALHOST; ROS_DOMAIN_ID is kept if set, else a random one).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(random.SystemRandom().randint(1, 100)))
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray  # noqa: E402

from circhyd_ros import topics  # noqa: E402
from circhyd_ros.bag.reader import BagReader  # noqa: E402
from circhyd_ros.core.control.registry import LAWS  # noqa: E402
from circhyd_ros.ros.health import status_values  # noqa: E402
from circhyd_ros.ros.interfaces import decode_labelled, stamp_to_ns  # noqa: E402
from circhyd_ros.ros.runtime import make_executor  # noqa: E402

MODULES = {"recorder": "circhyd_ros.ros.recorder_node", "controller": "circhyd_ros.ros.controller_node",
           "filter": "circhyd_ros.ros.filter_node", "plant": "circhyd_ros.ros.plant_node"}
NODE_NAMES = {"plant": "plant_sim", "filter": "angle_filter", "controller": "controller"}
PERIOD_NS = 1_000_000


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return math.nan


def final_counters(log: Path) -> dict:
    lines = [line for line in log.read_text().splitlines() if "final counters: " in line]
    return json.loads(lines[-1].split("final counters: ", 1)[1]) if lines else {}


class Monitor(Node):
    """The latest /diagnostics status of each node of the namespace."""

    def __init__(self, namespace: str, **kwargs):
        super().__init__("soak_monitor", **kwargs)
        self.namespace = namespace
        self.latest: dict[str, dict[str, str]] = {}
        self.levels: dict[str, int] = {}
        self.reports: dict[str, int] = {}
        self.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on, 100)

    def _on(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name.startswith(self.namespace + "/"):
                node = status.name[len(self.namespace) + 1:].split(":")[0]
                self.latest[node] = status_values(status)
                self.reports[node] = self.reports.get(node, 0) + 1
                self.levels[node] = status.level[0] if isinstance(status.level, bytes) else int(status.level)


def spin_for(executor, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)


def stamp_indices(reader: BagReader, topic: str, decode) -> list[int]:
    return [decode(m.data) // PERIOD_NS for m in reader.messages([topic])]


def gaps(indices: list[int]) -> int:
    """Samples missing between the first and the last index (indices in publication order)."""
    return sum(b - a - 1 for a, b in zip(indices, indices[1:]) if b > a + 1)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=600.0, help="length of the soak (default 600 s)")
    parser.add_argument("--warmup", type=float, default=5.0, help="seconds before the first memory reading")
    parser.add_argument("--compression", default="none", choices=("none", "zstd", "lz4"))
    parser.add_argument("--law", default="afsmc", choices=tuple(LAWS))
    parser.add_argument("--output", type=Path, default=None, help="directory for soak.mcap and the logs "
                        "(default: a temporary one)")
    parser.add_argument("--report-every", type=float, default=60.0, help="progress line period (s)")
    args = parser.parse_args(argv)
    out = args.output or Path(tempfile.mkdtemp(prefix="circhyd_soak_"))
    out.mkdir(parents=True, exist_ok=True)
    bag = out / "soak.mcap"
    ns = f"/soak_{uuid.uuid4().hex[:8]}"
    env = dict(os.environ, PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(REPO_ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    print(f"soak: {args.seconds:g} s in {ns} (ROS_DOMAIN_ID {os.environ['ROS_DOMAIN_ID']}), law {args.law}, "
          f"recording {bag} ({args.compression})", flush=True)

    context = Context()
    rclpy.init(context=context, args=[])
    monitor = Monitor(ns, context=context)
    executor = make_executor("events", context)
    executor.add_node(monitor)
    procs: dict[str, subprocess.Popen] = {}
    logs = {role: out / f"{role}.log" for role in MODULES}

    def start(role: str) -> None:
        cmd = [sys.executable, "-m", MODULES[role], "--ros-args", "-r", f"__ns:={ns}"]
        if role == "recorder":
            cmd += ["-p", f"path:={bag}", "-p", f"namespace:={ns}", "-p", "overwrite:=true",
                    "-p", f"compression:={args.compression}"]
        elif role == "controller":
            cmd += ["-p", f"law:={args.law}"]
        with open(logs[role], "w") as log:
            procs[role] = subprocess.Popen(cmd, cwd=REPO_ROOT, env=env, stdout=log, stderr=subprocess.STDOUT)

    try:
        # Recorder, controller and filter first; the plant (which starts the loop at once) once the
        # recorder reads their outputs, so that it records the loop from its first command.
        for role in ("recorder", "controller", "filter"):
            start(role)
        wanted = [f"{ns}/{t}" for t in (topics.VALVE_COMMAND, topics.JOINT_STATES, topics.REFERENCE,
                                         topics.CONTROLLER_DIAGNOSTICS)]

        def recorder_reads(topic_names) -> bool:
            return all(any(i.node_name == "recorder" for i in monitor.get_subscriptions_info_by_topic(t))
                       for t in topic_names)
        deadline = time.monotonic() + 60.0
        while not recorder_reads(wanted) and time.monotonic() < deadline:
            spin_for(executor, 0.1)
        start("plant")
        deadline = time.monotonic() + 60.0
        while time.monotonic() < deadline and not (
                all(monitor.latest.get(n, {}).get("watchdog") == "ok" for n in ("plant_sim", "controller"))
                and "angle_filter" in monitor.latest):
            if any(p.poll() is not None for p in procs.values()):
                raise RuntimeError("a process exited: " + ", ".join(
                    f"{r} ({p.returncode})" for r, p in procs.items() if p.poll() is not None))
            spin_for(executor, 0.1)
        else:
            if time.monotonic() >= deadline:
                raise RuntimeError("the graph did not start within 60 s")
        spin_for(executor, args.warmup)
        rss_start = {role: rss_mb(p.pid) for role, p in procs.items()}
        first = {n: dict(v) for n, v in monitor.latest.items()}       # counters at the start of the window
        t0 = time.monotonic()
        next_report = t0 + args.report_every
        while time.monotonic() - t0 < args.seconds:
            spin_for(executor, min(1.0, args.seconds - (time.monotonic() - t0)))
            if any(p.poll() is not None for p in procs.values()):
                raise RuntimeError("a process exited during the soak")
            if time.monotonic() >= next_report:
                next_report += args.report_every
                c, p = monitor.latest.get("controller", {}), monitor.latest.get("plant_sim", {})
                print(f"  {time.monotonic() - t0:7.0f} s: samples {p.get('samples')}, late {p.get('late')}, "
                      f"controller trips {c.get('watchdog_trips')}, plant trips {p.get('watchdog_trips')}, RSS MB "
                      + " ".join(f"{r} {rss_mb(q.pid):.1f}" for r, q in procs.items()), flush=True)
        rss_end = {role: rss_mb(p.pid) for role, p in procs.items()}
        # The counters of the soak itself: one more report from each node (stopping the nodes trips
        # the plant's watchdog by design: the controller stops first, so commands stop).
        seen = dict(monitor.reports)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not all(monitor.reports.get(n, 0) > seen.get(n, 0)
                                                      for n in NODE_NAMES.values()):
            spin_for(executor, 0.1)
        last = {n: dict(v) for n, v in monitor.latest.items()}
        # Stop the nodes (the controller first: its counts are then final before anything it reads
        # stops), then the recorder with everything drained.
        for role in ("controller", "filter", "plant"):
            procs[role].send_signal(signal.SIGINT)
            procs[role].wait(30)
        spin_for(executor, 0.5)
        procs["recorder"].send_signal(signal.SIGINT)
        procs["recorder"].wait(60)
        codes = {role: p.returncode for role, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
        executor.shutdown(timeout_sec=1.0)
        monitor.destroy_node()
        context.try_shutdown()

    final = {role: final_counters(logs[role]) for role in NODE_NAMES}
    plant, filt, ctrl = final["plant"], final["filter"], final["controller"]
    recorder_log = logs["recorder"].read_text()

    # -- the recording ---------------------------------------------------------------------------
    reader = BagReader(bag)
    counts = reader.message_counts()
    whole = reader.report.ok
    meta = reader.rosbag2_metadata or {}
    meta_counts = {e["topic_metadata"]["name"]: e["message_count"] for e in meta.get("topics_with_message_count", [])}
    counts_match = all(meta_counts.get(t) == n for t, n in counts.items())
    t = {name: f"{ns}/{name}" for name in (topics.MEASURED_JOINT_STATES, topics.GROUND_TRUTH, topics.JOINT_STATES,
                                          topics.VALVE_COMMAND, topics.REFERENCE, topics.CONTROLLER_DIAGNOSTICS)}

    def js_stamp(data: bytes) -> int:
        return stamp_to_ns(deserialize_message(data, JointState).header.stamp)

    def array_stamp(data: bytes) -> int:
        d = decode_labelled(deserialize_message(data, Float64MultiArray))
        return int(d["stamp_sec"]) * 1_000_000_000 + int(d["stamp_nanosec"])

    measured = stamp_indices(reader, t[topics.MEASURED_JOINT_STATES], js_stamp)
    truth = stamp_indices(reader, t[topics.GROUND_TRUTH], array_stamp)
    last_k = int(plant.get("last_stamp_ns", 0)) // PERIOD_NS
    def plant_topic(indices: list[int]) -> str:
        if not indices:
            return "none recorded"
        tail = max(last_k - indices[-1], 0)
        return f"{gaps(indices)}" + (f" (+{tail} at the plant's last sample)" if tail else "")
    lost = {
        topics.MEASURED_JOINT_STATES: plant_topic(measured),
        topics.GROUND_TRUTH: plant_topic(truth),
        topics.JOINT_STATES: int(filt.get("published", 0)) - counts.get(t[topics.JOINT_STATES], 0),
        topics.VALVE_COMMAND: (int(ctrl.get("commands", 0)) + int(ctrl.get("null_commands", 0))
                               - counts.get(t[topics.VALVE_COMMAND], 0)),
    }
    lost[topics.REFERENCE] = int(ctrl.get("published.reference", 0)) - counts.get(t[topics.REFERENCE], 0)
    lost[topics.CONTROLLER_DIAGNOSTICS] = (int(ctrl.get("published.diagnostics", 0))
                                           - counts.get(t[topics.CONTROLLER_DIAGNOSTICS], 0))
    total = sum(1 for _ in reader.messages())

    # -- report ----------------------------------------------------------------------------------
    def window(node: str, key: str) -> int:
        """How much a counter grew between the reports at the start and at the end of the soak."""
        return int(float(last.get(node, {}).get(key, 0))) - int(float(first.get(node, {}).get(key, 0)))
    samples = window("plant_sim", "samples")
    overruns = window("plant_sim", "overruns")
    late = window("plant_sim", "late")
    p_last = last.get("plant_sim", {})
    print(f"\nsoak of {args.seconds:g} s ({samples} samples; figures for the soak window after a {args.warmup:g} s "
          f"warm-up unless marked total), exit codes {codes}")
    on_time = 100.0 * (samples - overruns) / max(samples, 1)
    print(f"ticks on time:        {samples - overruns} of {samples} ({on_time:.3f} %)"
          f"; answered before the next tick {samples - late} ({100.0 * (samples - late) / max(samples, 1):.3f} %)")
    print(f"  last second: tick jitter p99 {p_last.get('jitter_p99_us')} us, command latency p99 "
          f"{p_last.get('latency_p99_us')} us")
    drops = "yes (see recorder.log)" if "dropped (queue full)" in recorder_log else "0"
    print("lost by the recorder: " + ", ".join(f"{k} {v}" for k, v in lost.items())
          + f" (total: published minus recorded, from the first recorded sample); recorder queue drops {drops}")
    print(f"lost in the loop:     estimates the controller missed {window('controller', 'samples_missed')}, "
          f"readings the filter bridged {window('angle_filter', 'samples_filled')}, filter re-initialised "
          f"{window('angle_filter', 'reinit_gap') + window('angle_filter', 'reinit_restart')} times "
          f"(total since start: {ctrl.get('samples_missed')} / {filt.get('samples_filled')})")
    print(f"watchdog trips:       controller {window('controller', 'watchdog_trips')} (null commands "
          f"{window('controller', 'null_commands')}), plant {window('plant_sim', 'watchdog_trips')}; total with "
          f"start-up and stopping: controller {ctrl.get('watchdog_trips')}, plant {plant.get('watchdog_trips')}")
    print(f"rejected inputs:      plant {window('plant_sim', 'rejected_total')} "
          f"(clamped {window('plant_sim', 'clamped')}), "
          f"filter {window('angle_filter', 'rejected_total')}, controller {window('controller', 'rejected_total')} "
          f"(law non-finite {window('controller', 'law_non_finite')})")
    print("resident memory MB:   " + ", ".join(
        f"{r} {rss_start[r]:.1f} -> {rss_end[r]:.1f} ({rss_end[r] - rss_start[r]:+.1f})" for r in procs))
    print(f"recording:            {bag.stat().st_size / 1e6:.1f} MB, {sum(counts.values())} messages on "
          f"{len(counts)} topics; reads back whole: {'yes' if whole and counts_match else 'NO'}"
          f" ({reader.report.describe()}; {total} messages read; counts equal to the rosbag2 metadata: {counts_match})")
    print("recorded per topic:   " + ", ".join(f"{k.replace(ns + '/', '')} {v}" for k, v in sorted(counts.items())))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
