"""A left and a right hip, /left_hip and /right_hip, each its own plant, filter and controller, at
1 kHz in real time in one process at once: no cross-talk.

Each topic of a hip has exactly its own hip's writer and reader (the graph's endpoint info), each
plant takes one command per sample (its counters: two controllers on one valve would double
them), and each joint follows its own reference (20 deg and 10 deg sines), not the other's.
"""
from __future__ import annotations

import math
import time

from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.plant_node import PlantSimulator

RUN_SECONDS = 2.5
AMPLITUDE_DEG = {"left_hip": 20.0, "right_hip": 10.0}
#: Topic -> (writer, readers) node names of one hip (the probe reads too and is left out).
LINKS = {names.MEASURED_JOINT_STATES: ("plant_sim", {"angle_filter"}),
         names.JOINT_STATES: ("angle_filter", {"controller"}),
         names.VALVE_COMMAND: ("controller", {"plant_sim"})}


def _endpoints(infos) -> set[tuple[str, str]]:
    return {(i.node_namespace, i.node_name) for i in infos if i.node_name != "probe"}


def test_left_and_right_hip_at_1khz_without_cross_talk(ros):
    hips = {}
    for side, amplitude in AMPLITUDE_DEG.items():
        ns = f"{ros.namespace}/{side}"
        plant = ros.add(PlantSimulator, namespace=ns, autostart=False)
        ros.add(AngleFilter, namespace=ns)
        ros.add(ControllerNode, namespace=ns, parameter_overrides=[
            Parameter("reference.amplitude_deg", value=amplitude)])
        seen = {"measured": {}, "reference": {}}
        ros.probe.create_subscription(JointState, f"{ns}/{names.MEASURED_JOINT_STATES}",
                                      lambda m, s=seen: s["measured"].__setitem__(names.stamp_to_ns(m.header.stamp),
                                                                                  m.position[0]), names.LOOP_QOS)
        ros.probe.create_subscription(JointState, f"{ns}/{names.REFERENCE}",
                                      lambda m, s=seen: s["reference"].__setitem__(names.stamp_to_ns(m.header.stamp),
                                                                                   m.position[0]), names.LOOP_QOS)
        hips[side] = (ns, plant, seen)
    assert ros.spin_until(lambda: all(p.connected() and p.loop_visible() for _, p, _ in hips.values()), 15.0)

    for topic, (writer, readers) in LINKS.items():       # the graph: each link within its own hip
        for ns, _, _ in hips.values():
            full = f"{ns}/{topic}"
            assert _endpoints(ros.probe.get_publishers_info_by_topic(full)) == {(ns, writer)}, full
            assert _endpoints(ros.probe.get_subscriptions_info_by_topic(full)) == {(ns, r) for r in readers}, full

    started = time.monotonic()
    for _, plant, _ in hips.values():
        plant.start()
    ros.spin_for(RUN_SECONDS)
    elapsed = time.monotonic() - started

    for side, (ns, plant, seen) in hips.items():
        stats = plant.stats
        assert stats.samples >= 0.5 * elapsed * 1000, f"{side}: {stats.samples} samples in {elapsed:.2f} s"
        # One command per sample (answers, plus "extra": a late one that came after the next tick).
        commands = plant.health.handled
        assert commands == stats.answers + stats.extra
        assert 0.95 * stats.samples - 5 <= commands <= stats.samples + 5, (
            f"{side}: {commands} commands for {stats.samples} samples")
        # Each joint follows its own reference (the other hip's is twice or half as large).
        common = sorted(set(seen["measured"]) & set(seen["reference"]))
        assert len(common) >= 0.5 * stats.samples, f"{side}: {len(common)} samples seen on both topics"
        error = max(abs(seen["measured"][k] - seen["reference"][k]) for k in common)
        peak = max(abs(seen["reference"][k]) for k in common)
        assert math.isclose(math.degrees(peak), AMPLITUDE_DEG[side], rel_tol=0.05), (side, math.degrees(peak))
        assert math.degrees(error) < 2.0, f"{side}: max |theta_d - angle| {math.degrees(error):.2f} deg"
        print(f"{side}: {stats.samples} samples in {elapsed:.2f} s, {stats.answers} answers ({stats.in_time} in "
              f"time, {stats.extra} extra), {commands} commands; peak {math.degrees(peak):.2f} deg, "
              f"max |e| {math.degrees(error):.3f} deg")
