#!/usr/bin/env python3
"""What waking up costs on this machine: prints, never asserts.

A 1 kHz loop sleeps between samples, and the work of each sample starts on a cold CPU (caches,
frequency, a descheduled virtual CPU). This times the same work -- a fixed piece of Python
arithmetic, and the publication of a JointState to a subscriber in the same process
(EventsExecutor) -- after a 1 ms sleep, after a 1 ms busy wait, and back to back. The gap
between the rows is what the graph pays per sample beyond its hot-loop cost.

Then the timing floor of a 1 kHz loop here, with no work at all: the period jitter of a plain
``time.sleep`` loop to absolute deadlines, and of a bare rclpy steady-clock timer on an
EventsExecutor (what the plant's tick is, minus the plant). No node can tick more evenly than
these. ``--hogs N`` runs N busy processes meanwhile (a loaded machine), ``--realtime-priority P``
runs the floor loops on SCHED_FIFO at P (what a node's ``realtime_priority`` does).

Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_wakeup.py``.  Sets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST if unset; choose a ROS_DOMAIN_ID of your own.
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.clock import Clock  # noqa: E402
from rclpy.clock_type import ClockType  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from circhyd_ros.ros import interfaces as names  # noqa: E402
from circhyd_ros.ros.runtime import make_executor, spin_for, spin_until  # noqa: E402

PAUSE_NS = 1_000_000


def _arithmetic() -> float:
    total = 0.0
    for i in range(300):
        total += math.sin(i * 0.1)
    return total


def _pause(mode: str) -> None:
    if mode == "after a 1 ms sleep":
        time.sleep(PAUSE_NS * 1e-9)
    elif mode == "after a 1 ms busy wait":
        start = time.perf_counter_ns()
        while time.perf_counter_ns() - start < PAUSE_NS:
            pass


def _timed(work, mode: str, repeats: int) -> np.ndarray:
    out = []
    for _ in range(repeats):
        _pause(mode)
        start = time.perf_counter_ns()
        work()
        out.append(time.perf_counter_ns() - start)
    return np.array(out[repeats // 10:]) * 1e-3


def _jitter_us(stamps_ns: list[int]) -> np.ndarray:
    return np.abs(np.diff(np.asarray(stamps_ns, dtype=float)) * 1e-3 - PAUSE_NS * 1e-3)


def sleep_loop_jitter_us(seconds: float) -> np.ndarray:
    """Period jitter (us) of a plain ``time.sleep`` loop to absolute 1 ms deadlines."""
    stamps, deadline = [], time.monotonic_ns()
    for _ in range(int(seconds * 1e9 / PAUSE_NS)):
        deadline += PAUSE_NS
        wait = deadline - time.monotonic_ns()
        if wait > 0:
            time.sleep(wait * 1e-9)
        stamps.append(time.monotonic_ns())
    return _jitter_us(stamps)


def bare_timer_jitter_us(ex, node: Node, seconds: float) -> np.ndarray:
    """Period jitter (us) of a bare 1 ms steady-clock timer of ``node``, spun on ``ex``."""
    stamps: list[int] = []
    timer = node.create_timer(PAUSE_NS * 1e-9, lambda: stamps.append(time.monotonic_ns()),
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
    spin_for(ex, seconds)
    node.destroy_timer(timer)
    return _jitter_us(stamps)


@contextlib.contextmanager
def busy_processes(n: int):
    """``n`` processes spinning in Python for the duration of the block: a loaded machine."""
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--repeats", type=int, default=2000)
    parser.add_argument("--floor-seconds", type=float, default=10.0, help="length of each timing-floor run")
    parser.add_argument("--hogs", type=int, default=0, help="busy processes running during the timing floor")
    parser.add_argument("--realtime-priority", type=int, default=0, help="SCHED_FIFO priority of the floor loops")
    args = parser.parse_args()
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ex = make_executor("events", ctx)
    nodes = [Node("wakeup_pub", context=ctx), Node("wakeup_sub", context=ctx)]
    try:
        for node in nodes:
            ex.add_node(node)
        pub = nodes[0].create_publisher(JointState, "wakeup_joint_states", names.LOOP_QOS)
        nodes[1].create_subscription(JointState, "wakeup_joint_states", lambda msg: None, names.LOOP_QOS)
        if not spin_until(ex, lambda: pub.get_subscription_count() > 0, 10.0):
            print("the subscriber did not match")
            return 1
        msg = JointState(name=["hip_joint"], position=[0.0])      # a typed message, as rclpy users publish

        def publish() -> None:
            pub.publish(msg)
            ex.spin_once(timeout_sec=0.0)      # deliver, as the loop would

        print(f"bench_wakeup: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; us, p50 / p99")
        for title, work in (("300 math.sin in Python", _arithmetic), ("publish a JointState, deliver it", publish)):
            print(f"  {title}:")
            for mode in ("after a 1 ms sleep", "after a 1 ms busy wait", "back to back"):
                t = _timed(work, mode, args.repeats)
                print(f"    {mode:24s} {np.percentile(t, 50):7.1f} / {np.percentile(t, 99):7.1f}")
        print(f"  timing floor, 1 kHz with no work, {args.floor_seconds:g} s, {args.hogs} busy processes, "
              f"{f'SCHED_FIFO {args.realtime_priority}' if args.realtime_priority else 'normal scheduler'}: "
              "period jitter p50 / p99 / p99.9 (us)")
        with busy_processes(args.hogs):
            if args.realtime_priority:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(args.realtime_priority))
            try:
                for title, jitter in (("time.sleep loop", lambda: sleep_loop_jitter_us(args.floor_seconds)),
                                      ("bare rclpy timer",
                                       lambda: bare_timer_jitter_us(ex, nodes[0], args.floor_seconds))):
                    j = jitter()
                    print(f"    {title:24s} {np.percentile(j, 50):7.1f} / {np.percentile(j, 99):7.1f} / "
                          f"{np.percentile(j, 99.9):7.1f}")
            finally:
                if args.realtime_priority:
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    finally:
        ex.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        ctx.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
