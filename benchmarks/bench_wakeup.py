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
runs the floor loops' thread on SCHED_FIFO at P (a node's ``realtime_priority`` sets every
thread of its process).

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
from collections.abc import Sequence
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
from rclpy.serialization import serialize_message  # noqa: E402
from rclpy.task import Future  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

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


#: Answers arriving later than this after the last sample are not the loop's (a controller's
#: watchdog publishes null commands once the samples stop, 5 ms after the last one by default).
ANSWER_CUTOFF_NS = 3_000_000


def answer_figures(published_ns: Sequence[int], arrived_ns: Sequence[int]) -> dict[str, float]:
    """In time and latency of a loop, from the instants (monotonic ns) its samples went out and
    its answers came in, counted two ways (the last sample, with no next one, is left out):

    * as the plant counts them (``plant_in_time``, ``plant_latency_p50/p99``): the first answer
      after a sample's publication and before the next one's is that sample's; a sample with none
      is late. A late answer thus counts for the sample it falls after, with the latency from that
      one: neither figure sees a delay beyond one period.
    * order-matched (``in_time``, ``latency_p50/p99``): the n-th answer answers the n-th sample,
      as it does when every sample is answered once; in time if it arrived before sample n+1
      went out, and the latency of every answer, late ones included. With as many answers as
      samples only: else ``unanswered`` (fewer) or ``extra`` (more: a controller's watchdog
      nulls after a stall) says by how many, and these figures are NaN.

    Percentiles in us, fractions in %; answers more than :data:`ANSWER_CUTOFF_NS` after the last
    sample are ignored.
    """
    p = np.asarray(published_ns, dtype=np.int64)
    a = np.sort(np.asarray(arrived_ns, dtype=np.int64))
    nan = math.nan
    out = dict.fromkeys(("in_time", "latency_p50", "latency_p99", "plant_in_time", "plant_latency_p50",
                         "plant_latency_p99"), nan)
    if len(p) < 2:
        return {**out, "unanswered": float(len(p)), "extra": 0.0}
    a = a[a <= p[-1] + ANSWER_CUTOFF_NS]
    n = len(p) - 1
    first = np.searchsorted(a, p[:-1], side="left")          # first answer at or after each sample
    answered = first < len(a)
    latency = np.where(answered, a[np.minimum(first, len(a) - 1)] - p[:-1], 0) if len(a) else np.zeros(n, np.int64)
    window = answered & (latency < p[1:] - p[:-1])
    out["plant_in_time"] = 100.0 * window.sum() / n
    if window.any():
        out["plant_latency_p50"], out["plant_latency_p99"] = np.percentile(latency[window], (50, 99)) * 1e-3
    if len(a) == len(p):
        matched = a[:n] - p[:n]
        out["in_time"] = 100.0 * float(np.count_nonzero(a[:n] < p[1:])) / n
        out["latency_p50"], out["latency_p99"] = np.percentile(matched, (50, 99)) * 1e-3
    return {**out, "unanswered": float(max(len(p) - len(a), 0)), "extra": float(max(len(a) - len(p), 0))}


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


class BareGraph:
    """The graph's shape with no work in it: what rclpy, DDS and three Python callbacks cost here.

    Three nodes, the loop topics' QoS, serialized messages as the real nodes exchange them: a
    ticker publishes a fixed JointState (the measurement), a relay passes its bytes on (the
    filter), an answerer replies with a fixed Float64 (the controller), the ticker times the
    answer. Real time: the ticker is a 1 kHz steady-clock timer; lock-step (``lockstep=True``):
    each answer publishes the next measurement at once, ``samples`` times (:attr:`done`).
    ``parts`` says which of the three live in this process (the others in other processes).
    What the real graph costs beyond these figures is its own code.
    """

    PARTS = ("ticker", "relay", "answerer")

    def __init__(self, context: Context | None, namespace: str, *, lockstep: bool = False, samples: int = 0,
                 parts: tuple[str, ...] = PARTS):
        unknown = set(parts) - set(self.PARTS)
        if unknown:
            raise ValueError(f"unknown part(s) {sorted(unknown)} (parts are {self.PARTS})")
        kw = {"context": context, "namespace": namespace, "use_global_arguments": False}
        self.nodes = [Node(f"bare_{part}", **kw) for part in parts]
        qos = names.LOOP_QOS
        self.lockstep, self.samples = lockstep, samples
        self.ticks: list[int] = []          # monotonic instants of the ticks (real time)
        self.published_ns: list[int] = []   # ... of each measurement's publication
        self.arrived_ns: list[int] = []     # ... of each answer's arrival
        self.done = Future()
        self._timer = None
        self._pub = self._answers = None
        for part, node in zip(parts, self.nodes):
            if part == "ticker":
                self._measurement = serialize_message(JointState(name=["hip_joint"], position=[0.0]))
                self._pub = node.create_publisher(JointState, "bare_measured", qos)
                self._answers = node.create_subscription(Float64, "bare_command", self._on_answer, qos, raw=True)
            elif part == "relay":
                estimate_pub = node.create_publisher(JointState, "bare_estimate", qos)
                node.create_subscription(JointState, "bare_measured", estimate_pub.publish, qos, raw=True)
            else:            # answerer
                command, command_pub = serialize_message(Float64(data=0.0)), node.create_publisher(
                    Float64, "bare_command", qos)
                node.create_subscription(JointState, "bare_estimate", lambda _: command_pub.publish(command), qos,
                                         raw=True)

    def connected(self) -> bool:
        """The ticker's measurement has a reader and its answer a writer, and the relay's topic
        both (as the ticker's node sees the graph: the relay and answerer may be elsewhere)."""
        ticker = self.nodes[0]
        return (self._pub.get_subscription_count() > 0 and self._answers.get_publisher_count() > 0
                and ticker.count_publishers("bare_estimate") > 0 and ticker.count_subscribers("bare_estimate") > 0)

    def start(self) -> None:
        if not self.lockstep:
            self._timer = self.nodes[0].create_timer(PAUSE_NS * 1e-9, self._on_tick,
                                                     clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._publish()

    def stop(self) -> None:
        if self._timer is not None:
            self._timer.cancel()

    @property
    def sent(self) -> int:
        return len(self.published_ns)

    @property
    def answered(self) -> int:
        return len(self.arrived_ns)

    def _publish(self) -> None:
        self.published_ns.append(time.monotonic_ns())
        self._pub.publish(self._measurement)

    def _on_tick(self) -> None:
        self.ticks.append(time.monotonic_ns())
        self._publish()

    def _on_answer(self, _data: bytes) -> None:
        self.arrived_ns.append(time.monotonic_ns())
        if self.lockstep:
            if self.sent < self.samples:
                self._publish()
            elif not self.done.done():
                self.done.set_result(self.sent)

    def figures(self) -> dict[str, float]:
        """:func:`answer_figures` of the run (``unanswered``: measurements lost on any of the
        three hops) and the period jitter percentiles (us)."""
        jitter = _jitter_us(self.ticks) if len(self.ticks) > 1 else np.array([math.nan])
        return {**answer_figures(self.published_ns, self.arrived_ns), "jitter_p50": float(np.percentile(jitter, 50)),
                "jitter_p99": float(np.percentile(jitter, 99))}


@contextlib.contextmanager
def bare_graph(kind: str, *, lockstep: bool = False, samples: int = 0, namespace: str | None = None,
               parts: tuple[str, ...] = BareGraph.PARTS, connect_timeout: float = 10.0):
    """A connected :class:`BareGraph` (of ``parts``) on an executor of ``kind`` and a private
    context (None if it does not connect within ``connect_timeout``), and the executor; torn down
    on exit."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    ex = make_executor(kind, ctx)
    graph = None
    try:
        graph = BareGraph(ctx, namespace or f"/bare_{os.getpid()}_{time.monotonic_ns()}", lockstep=lockstep,
                          samples=samples, parts=parts)
        for node in graph.nodes:
            ex.add_node(node)
        yield (graph, ex) if spin_until(ex, graph.connected, connect_timeout) else (None, ex)
    finally:
        ex.shutdown(timeout_sec=1.0)
        for node in graph.nodes if graph is not None else ():
            node.destroy_node()
        ctx.try_shutdown()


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
