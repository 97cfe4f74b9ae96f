#!/usr/bin/env python3
"""Where a lock-step sample's time goes in the three nodes: prints, never asserts.

Runs the three nodes in one process in lock-step (``bench_graph.lockstep_three_nodes``): once
as they are, for the steps per second, then with their callbacks and the main pieces inside
them timed (``time.perf_counter_ns`` around each call, only while the plant runs). Prints wall
microseconds per simulated sample for each piece, nested pieces indented under the callback
that calls them, and what is left of the uninstrumented sample for the executor's dispatch and
delivery. The timing's own cost is measured first (a timed empty function) and taken off: the
part booked inside each timed call, and for a callback the whole cost of the timed calls
nested in it. Before the graph, the same experiment in the pure core (``simulate``, the same
samples and commands, no ROS) gives the physics and the law with their code and data hot;
after it, the bare graph (the same three nodes' topics and QoS with no work,
``bench_wakeup.BareGraph``), untimed.

Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_step_breakdown.py [--seconds 5]``.
Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST if unset; choose a ROS_DOMAIN_ID of your own.
"""
from __future__ import annotations

import argparse
import functools
import os
import sys
import time
from collections import Counter
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
sys.path.insert(0, str(Path(__file__).resolve().parent))
import bench_graph  # noqa: E402  (puts the repository on sys.path)

import rclpy.publisher  # noqa: E402
import rclpy.timer  # noqa: E402

from circhyd_ros.core.closed_loop import ExperimentConfig, simulate  # noqa: E402
from circhyd_ros.core.control.base import Controller  # noqa: E402
from circhyd_ros.core.fast.stepper import CompiledPlant  # noqa: E402
from circhyd_ros.core.plant import NonlinearPlant  # noqa: E402
from circhyd_ros.core.sensor import AngleSensor  # noqa: E402
from circhyd_ros.ros import cdr, controller_node, filter_node, health  # noqa: E402
from circhyd_ros.ros.controller_node import ControllerNode  # noqa: E402
from circhyd_ros.ros.filter_node import AngleFilter  # noqa: E402
from circhyd_ros.ros.parameters import NodeParameters  # noqa: E402
from circhyd_ros.ros.plant_node import PlantSimulator  # noqa: E402
from circhyd_ros.ros.plant_step import PlantStep  # noqa: E402


def _laws(cls: type = Controller) -> list[type]:
    """Controller and all its subclasses (each class that defines ``update`` gets timed)."""
    return [cls, *(sub for direct in cls.__subclasses__() for sub in _laws(direct))]


PHYSICS = "plant physics, one sample (eqs 1-8)"
LAW = "control law (eq 25 for afsmc)"
#: The callbacks, each with pieces that run inside it: (owner, method, label, depth).
CALLBACKS = (
    (PlantSimulator, "_on_command", "plant_sim: valve_command callback", 0),
    (NonlinearPlant, "step", PHYSICS, 1),          # the pure core's (simulate)
    (CompiledPlant, "step", PHYSICS, 1),           # the plant node's
    (PlantStep, "publish", "sensor read, encode, publish the next sample", 1),
    (AngleFilter, "_on_measurement", "angle_filter: measured_joint_states callback", 0),
    (ControllerNode, "_on_state", "controller: joint_states callback", 0),
    *((cls, "update", LAW, 1) for cls in _laws() if "update" in vars(cls)),
    (ControllerNode, "_publish_command", "encode, publish valve_command", 1),
)
#: Pieces summed over all three callbacks.
ACROSS = (
    (rclpy.publisher.Publisher, "publish", "rclpy publish", 0),
    (cdr.JointStateCodec, "unpack", "JointState decode (filter, controller)", 0),
    (cdr.JointStateCodec, "pack", "JointState encode (plant, filter)", 0),
    (health.NodeHealth, "begin", "NodeHealth begin + end (3 nodes)", 0),
    (health.NodeHealth, "end", "NodeHealth begin + end (3 nodes)", 0),
    (controller_node, "accept_joint_state", "accept_joint_state: input checks (filter, controller)", 0),
    (filter_node, "accept_joint_state", "accept_joint_state: input checks (filter, controller)", 0),
    (NodeParameters, "take_changes", "NodeParameters.take_changes (3 nodes)", 0),
    (rclpy.timer.Timer, "reset", "controller watchdog: Timer.reset", 0),
    (health.Watchdog, "feed", "Watchdog.feed (plant, controller)", 0),
    (PlantSimulator, "_valid_command", "plant: command validation", 0),
    (AngleSensor, "read", "plant: sensor model", 0),
)
TIMED = CALLBACKS + ACROSS


class Timing:
    """Totals (ns) and calls per label of the timed methods, counted while :attr:`on`; each timed
    call also counts into :attr:`nested` of the depth-0 callbacks it runs inside."""

    def __init__(self) -> None:
        self.totals: Counter = Counter()
        self.calls: Counter = Counter()
        self.nested: Counter = Counter()
        self.on = False
        self._timed_calls = 0
        self.booked_ns = self.full_ns = 0.0       # calibration: see :meth:`calibrate`

    def clear(self) -> None:
        self.totals.clear()
        self.calls.clear()
        self.nested.clear()

    def wrap(self, function, label: str, callback: bool):
        def wrapper(*args, **kwargs):
            if not self.on:
                return function(*args, **kwargs)
            self._timed_calls += 1
            before = self._timed_calls
            start = time.perf_counter_ns()
            try:
                return function(*args, **kwargs)
            finally:
                self.totals[label] += time.perf_counter_ns() - start
                self.calls[label] += 1
                if callback:
                    self.nested[label] += self._timed_calls - before
        return functools.wraps(function)(wrapper)

    def calibrate(self, n: int = 200_000) -> None:
        """The timing's cost per call: booked inside the timed span, and whole (call included)."""
        def empty():
            return None
        timed = self.wrap(empty, "(calibration)", False)
        self.on = True
        start = time.perf_counter_ns()
        for _ in range(n):
            timed()
        whole = time.perf_counter_ns() - start
        start = time.perf_counter_ns()
        for _ in range(n):
            empty()
        plain = time.perf_counter_ns() - start
        self.on = False
        self.booked_ns = self.totals.pop("(calibration)") / n
        self.calls.pop("(calibration)")
        self.full_ns = (whole - plain) / n

    def us_per_sample(self, label: str, samples: int) -> float:
        """A label's time per sample less the timing's own cost."""
        ns = self.totals[label] - self.calls[label] * self.booked_ns - self.nested[label] * self.full_ns
        return ns * 1e-3 / samples


def instrument(timing: Timing) -> list[tuple[object, str, object]]:
    """Wrap every method of :data:`TIMED` (before the nodes are built: they bind their callbacks),
    and the plant's start and finish to switch the timing on and off; the originals, to restore."""
    originals = []
    for owner, name, label, depth in TIMED:
        function = getattr(owner, name)
        originals.append((owner, name, function))
        setattr(owner, name, timing.wrap(function, label, callback=(owner, name, label, depth) in CALLBACKS
                                         and depth == 0))
    start, finish = PlantSimulator.start, PlantSimulator._finished
    originals += [(PlantSimulator, "start", start), (PlantSimulator, "_finished", finish)]

    def timed_start(self):
        start(self)
        timing.on = True

    def timed_finish(self, k: int):
        timing.on = False
        finish(self, k)
    PlantSimulator.start, PlantSimulator._finished = timed_start, timed_finish
    return originals


def restore(originals) -> None:
    for owner, name, function in originals:
        setattr(owner, name, function)


def core_run_us(config: ExperimentConfig, timing: Timing) -> dict[str, float]:
    """us per sample of the timed physics and law in the same experiment run by the pure core (no
    ROS): the same samples, commands and physics as the lock-step graph (which reproduces it)."""
    timing.clear()
    timing.on = True
    simulate(config)
    timing.on = False
    return {label: timing.us_per_sample(label, config.samples) for label in (PHYSICS, LAW)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per run")
    parser.add_argument("--repeat", type=int, default=2, help="timed runs (the first warms up; the last is printed)")
    args = parser.parse_args()
    config = ExperimentConfig(duration=args.seconds)     # lockstep_three_nodes runs the same samples
    samples = config.samples
    timing = Timing()
    timing.calibrate()
    originals = instrument(timing)
    try:
        core = core_run_us(config, timing)
    finally:
        restore(originals)
    steps_per_s = bench_graph.lockstep_three_nodes("events", args.seconds)       # untimed, right before
    originals = instrument(timing)
    try:
        for _ in range(max(args.repeat, 1)):
            timing.clear()
            timed_steps_per_s = bench_graph.lockstep_three_nodes("events", args.seconds)
    finally:
        restore(originals)
    print(f"bench_step_breakdown: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}; lock-step, three "
          f"nodes, one process, {args.seconds:g} simulated s: {steps_per_s:.0f} steps/s = {1e6 / steps_per_s:.1f} us "
          f"per sample untimed, just before the timed runs ({timed_steps_per_s:.0f} timed; the timing's cost per call, "
          f"{timing.booked_ns * 1e-3:.2f} us inside the span and {timing.full_ns * 1e-3:.2f} us whole, is taken off "
          f"below); us per sample:")
    for title, group in (("the callbacks, inclusive", CALLBACKS), ("across the three callbacks", ACROSS)):
        print(f"  {title}:")
        for label in dict.fromkeys(entry[2] for entry in group):
            depth = next(d for *_, lbl, d in group if lbl == label)
            us = timing.us_per_sample(label, samples)
            calls = timing.calls[label] / samples
            print(f"    {'  ' * depth}{label:{56 - 2 * depth}s} {us:7.1f}   ({calls:.2f} calls per sample)")
    # Within the timed run: its wall time per sample less the callbacks as measured and their own
    # timing's cost outside the measured spans.
    timed_per_sample = 1e6 / timed_steps_per_s
    raw = sum(timing.totals[label] + timing.calls[label] * (timing.full_ns - timing.booked_ns)
              for _, _, label, depth in CALLBACKS if depth == 0) * 1e-3 / samples
    print(f"  dispatch and delivery (the timed run's sample less its callbacks): {timed_per_sample - raw:.1f}")
    print(f"  the same experiment in the pure core (no ROS): physics {core[PHYSICS]:.1f}, control law "
          f"{core[LAW]:.1f} us per sample")
    bare = bench_graph.lockstep_bare_graph("events", args.seconds)
    print(f"  bare graph (no work, same topics, untimed): {bare:.0f} steps/s = {1e6 / bare:.1f} us per sample")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
