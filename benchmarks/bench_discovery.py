#!/usr/bin/env python3
"""How long the graph's links take to appear and to match between DDS participants: prints, never asserts.

Why the lock-step plant re-sends sample 0 (``plant_node.START_RESEND``): the plant can see the
whole loop in the ROS graph while the filter and the controller have not matched each other yet.
Each trial builds plant_sim (lock-step, not started) and angle_filter, each on its own rclpy
Context (its own DDS participant, as in separate processes), spins them for ``--settle`` s, then
adds the controller on a third Context and records, in ms after the controller was built, when
the plant saw its own links (``connected``), when it saw the whole loop (``loop_visible``), and
when the filter's joint_states writer and the controller's joint_states reader matched.

Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_discovery.py [--trials 5]``.
Sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST if unset; choose a ROS_DOMAIN_ID of your own.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import numpy as np  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from circhyd_ros.ros.controller_node import ControllerNode  # noqa: E402
from circhyd_ros.ros.filter_node import AngleFilter  # noqa: E402
from circhyd_ros.ros.plant_node import PlantSimulator  # noqa: E402
from circhyd_ros.ros.runtime import make_executor  # noqa: E402

EVENTS = ("plant: own links", "plant: whole loop visible", "filter writer matched", "controller reader matched")


def _on_own_context(cls, namespace: str, **kwargs):
    """``cls`` on a Context (a DDS participant) of its own, with its executor."""
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = cls(context=ctx, namespace=namespace, **kwargs)
    ex = make_executor("events", ctx)
    ex.add_node(node)
    return ctx, node, ex


def trial(settle: float, timeout: float) -> dict[str, float]:
    """One trial: ms after the controller's construction at which each of :data:`EVENTS` held."""
    ns = f"/bench_discovery_{uuid.uuid4().hex[:8]}"
    sim_time = [Parameter("use_sim_time", value=True)]
    lockstep = [Parameter("lockstep", value=True)]
    parts = [_on_own_context(PlantSimulator, ns, autostart=False, parameter_overrides=lockstep),
             _on_own_context(AngleFilter, ns, parameter_overrides=sim_time)]
    try:
        def spin() -> None:
            for _, _, ex in parts:
                ex.spin_once(timeout_sec=0.0005)
        end = time.monotonic() + settle
        while time.monotonic() < end:
            spin()
        t0 = time.monotonic()
        parts.append(_on_own_context(ControllerNode, ns, parameter_overrides=sim_time))
        (_, plant, _), (_, filt, _), (_, ctrl, _) = parts
        checks = dict(zip(EVENTS, (plant.connected, plant.loop_visible, lambda: filt.subscribers() > 0,
                                   ctrl.connected)))
        seen: dict[str, float] = {}
        while len(seen) < len(checks) and time.monotonic() - t0 < timeout:
            spin()
            now = (time.monotonic() - t0) * 1e3
            for name, check in checks.items():
                if name not in seen and check():
                    seen[name] = now
        return {name: seen.get(name, float("nan")) for name in EVENTS}
    finally:
        for ctx, node, ex in parts:
            ex.shutdown(timeout_sec=1.0)
            node.destroy_node()
            ctx.try_shutdown()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=5)
    parser.add_argument("--settle", type=float, default=1.0, help="seconds plant and filter run before the controller")
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for every link per trial")
    args = parser.parse_args()
    print(f"bench_discovery: {args.trials} trials, controller added {args.settle:g} s after plant and filter, "
          f"each node its own participant; ms after the controller was built (nan: not within {args.timeout:g} s)")
    rows = [trial(args.settle, args.timeout) for _ in range(args.trials)]
    for i, row in enumerate(rows, 1):
        print(f"  trial {i}: " + "; ".join(f"{name} {row[name]:.1f}" for name in EVENTS))
    for name in EVENTS:
        values = np.array([row[name] for row in rows])
        print(f"  {name:28s} median {np.nanmedian(values):8.1f}  max {np.nanmax(values):8.1f} ms")
    late = sum(1 for row in rows if row[EVENTS[1]] + 100.0 < max(row[EVENTS[2]], row[EVENTS[3]]))
    print(f"  trials in which the filter and controller matched more than 100 ms after the plant saw the loop: "
          f"{late} of {len(rows)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
