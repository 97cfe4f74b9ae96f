#!/usr/bin/env python3
"""Cost of recording at 1 kHz on this machine: prints, never asserts.

1. Writer alone (no ROS): the 1 kHz graph's message mix (5 topics at 1 kHz + 1 Hz diagnostics,
   real CDR sizes) fed to ThreadedBagWriter at the real rate for ``--seconds`` s, per
   compression: caller's cost per message (the ``write`` call on the control path), total CPU
   per message and in % of one core (writer thread included), bytes per minute.
2. The real-time graph (plant_sim, angle_filter, controller in one process, EventsExecutor)
   without and with the in-process Recorder (every topic of its namespace, per compression):
   commands in time, tick period jitter p50/p99, latency p99, recorded == published.

Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_recorder.py --seconds 20``.
"""
from __future__ import annotations

import argparse
import os
import resource
import sys
import tempfile
import time
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402

from circhyd_ros.bag.reader import BagReader  # noqa: E402
from circhyd_ros.bag.writer import ThreadedBagWriter  # noqa: E402
from circhyd_ros.core.params import TimingParameters  # noqa: E402

COMPRESSIONS = ("none", "zstd", "lz4")


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _graph_payloads() -> list[tuple[str, str, bytes, int]]:
    """(topic, type, CDR bytes, every n-th sample) like the graph's topics."""
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64, Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

    from circhyd_ros.ros import interfaces as names

    h = Header(stamp=Time(sec=12, nanosec=345_000_000))
    diag = names.fill(names.labelled_message(names.DIAGNOSTIC_FIELDS), [0.1 * i for i in range(17)])
    truth = names.fill(names.labelled_message(names.GROUND_TRUTH_FIELDS), [0.3 * i for i in range(11)])
    status = DiagnosticArray(header=h, status=[DiagnosticStatus(name="plant_sim loop", message="ok", values=[
        KeyValue(key=f"key_{i}", value=f"{i * 1.2345:.4f}") for i in range(12)])])
    js = JointState(header=h, name=["hip"], position=[0.1], velocity=[0.2], effort=[0.3])
    del Float64MultiArray, MultiArrayDimension, MultiArrayLayout
    return [("measured_joint_states", "sensor_msgs/msg/JointState",
             serialize_message(JointState(header=h, name=["hip"], position=[0.1])), 1),
            ("joint_states", "sensor_msgs/msg/JointState", serialize_message(js), 1),
            ("reference", "sensor_msgs/msg/JointState", serialize_message(js), 1),
            ("valve_command", "std_msgs/msg/Float64", serialize_message(Float64(data=1.5)), 1),
            ("controller/diagnostics", "std_msgs/msg/Float64MultiArray", serialize_message(diag), 1),
            ("plant/ground_truth", "std_msgs/msg/Float64MultiArray", serialize_message(truth), 1),
            ("/clock", "rosgraph_msgs/msg/Clock", serialize_message(Clock(clock=h.stamp)), 1),
            ("diagnostics", "diagnostic_msgs/msg/DiagnosticArray", serialize_message(status), 1000)]


def writer_alone(seconds: float, directory: Path) -> None:
    payloads = _graph_payloads()
    per_second = sum(1000 // every for *_, every in payloads)
    print(f"1. writer alone: {len(payloads)} topics, {per_second} messages/s, {seconds:g} s per compression")
    print(f"   {'compression':<12}{'write() us/msg':>15}{'CPU us/msg':>12}{'CPU %':>8}{'MB/min':>9}{'dropped':>9}")
    for compression in COMPRESSIONS:
        path = directory / f"alone_{compression}.mcap"
        w = ThreadedBagWriter(path, compression=compression).open()
        ids = [w.add_topic(t, ty) for t, ty, _, _ in payloads]
        idle = _cpu()
        t0 = time.monotonic()
        c0 = _cpu()
        call = 0.0
        n = 0
        k = 0
        while True:
            k += 1
            now = time.monotonic()
            if now - t0 >= seconds:
                break
            stamp = time.time_ns()
            a = time.perf_counter()
            for cid, (_, _, data, every) in zip(ids, payloads):
                if k % every == 0:
                    w.write(cid, data, stamp)
                    n += 1
            call += time.perf_counter() - a
            delay = t0 + k * 1e-3 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        summary = w.close()
        wall = time.monotonic() - t0
        cpu = _cpu() - c0
        del idle
        size = path.stat().st_size
        print(f"   {compression:<12}{1e6 * call / n:15.2f}{1e6 * cpu / n:12.2f}{100 * cpu / wall:8.1f}"
              f"{size / wall * 60 / 1e6:9.2f}{summary.dropped:9d}")
    print("   (CPU includes the 1 kHz feeding loop itself; write() is the cost on the control path)")


def _graph_run(seconds: float, compression: str | None, directory: Path) -> dict:
    from circhyd_ros.ros.controller_node import ControllerNode
    from circhyd_ros.ros.filter_node import AngleFilter
    from circhyd_ros.ros.plant_node import PlantSimulator
    from circhyd_ros.ros.recorder_node import graph_topics, run_recorder
    from circhyd_ros.ros.runtime import make_executor, spin_until

    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ns = f"/bench_rec_{uuid.uuid4().hex[:8]}"
    ex = make_executor("events", ctx)
    nodes, rec = [], None
    window = int(1.1 * seconds / TimingParameters().sample_period) + 10
    out: dict = {}
    try:
        plant = PlantSimulator(context=ctx, namespace=ns, autostart=False, stats_window=window)
        nodes = [plant, AngleFilter(context=ctx, namespace=ns), ControllerNode(context=ctx, namespace=ns)]
        for node in nodes:
            ex.add_node(node)
        wanted = [t for t in graph_topics(ns, lockstep=False) if t != "/parameter_events"]
        if compression is not None:
            rec = run_recorder(ctx, directory / f"graph_{compression}", namespace=ns, compression=compression)
            ex.add_node(rec.node)
            rec.start()
        ready = (lambda: plant.connected() and rec.connected(wanted)) if rec else plant.connected
        if not spin_until(ex, ready, 15.0):
            out["error"] = "graph did not connect"
            return out
        c0, t0 = _cpu(), time.monotonic()
        plant.start()
        spin_until(ex, lambda: False, seconds)
        wall, cpu = time.monotonic() - t0, _cpu() - c0
        plant.max_samples = plant.sample_index + 1
        spin_until(ex, lambda: False, 0.3)
        out.update(plant.stats.summary(plant.sample_period), wall=wall, cpu=cpu)
        if rec is not None:
            rec.drain(ex)
            summary = rec.close()
            out["recorded"] = summary.counts.get(f"{ns}/measured_joint_states", 0)
            out["dropped"] = summary.dropped
            out["bytes_per_min"] = summary.bytes / wall * 60
            reader = BagReader(summary.path)
            out["file_ok"] = reader.report.ok
    finally:
        ex.shutdown(timeout_sec=1.0)
        if rec is not None and not rec._closed:
            rec.close()
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()
    return out


def graph_with_recording(seconds: float, directory: Path) -> None:
    print(f"2. real-time graph, one process, EventsExecutor, {seconds:g} s per case")
    print(f"   {'recording':<12}{'in time %':>10}{'jitter p50/p99 us':>19}{'latency p99 us':>15}"
          f"{'CPU %':>7}{'rec/pub':>16}{'MB/min':>8}")
    for compression in (None,) + COMPRESSIONS:
        r = _graph_run(seconds, compression, directory)
        label = "off" if compression is None else compression
        if "error" in r:
            print(f"   {label:<12}{r['error']}")
            continue
        recpub = "" if compression is None else f"{r['recorded']}/{int(r['samples'])}"
        mb = "" if compression is None else f"{r['bytes_per_min'] / 1e6:.2f}"
        print(f"   {label:<12}{100 * r['in_time_fraction']:10.3f}{r['jitter_p50_us']:9.1f} /{r['jitter_p99_us']:7.1f}"
              f"{r['latency_p99_us']:15.1f}{100 * r['cpu'] / r['wall']:7.1f}{recpub:>16}{mb:>8}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="seconds per case")
    parser.add_argument("--skip-graph", action="store_true", help="only the writer-alone part")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="bench_recorder_") as tmp:
        writer_alone(args.seconds, Path(tmp))
        if not args.skip_graph:
            graph_with_recording(args.seconds, Path(tmp))
    return 0


if __name__ == "__main__":
    sys.exit(main())
