#!/usr/bin/env python3
"""Cost of one loop message on this machine, typed vs serialized (circhyd_ros.ros.cdr): prints, never asserts.

For sensor_msgs/JointState (one joint, position, velocity, effort) and std_msgs/Float64: one
publish and its take by a subscription of the same process, on an EventsExecutor, back to back
(warm caches), per message:

* typed: ``publish(msg)`` and a typed subscription (rclpy converts to and from Python objects);
* serialized: ``publish(codec.pack(...))`` and a ``raw=True`` subscription decoded with the codec,
  which is what the plant, filter and controller do.

Then the encode and decode calls alone (rclpy's serialize_message / deserialize_message against
the codec).  Run: ``AMENT_PREFIX_PATH=$VIRTUAL_ENV python benchmarks/bench_messages.py`` (sets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST if unset; use a ROS_DOMAIN_ID of your own).
"""
from __future__ import annotations

import argparse
import os
import sys
import time
import timeit
import uuid
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))

import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from circhyd_ros.ros import cdr  # noqa: E402
from circhyd_ros.ros import interfaces as names  # noqa: E402
from circhyd_ros.ros.runtime import make_executor, spin_until  # noqa: E402

JOINT = "hip_joint"


def round_trips(node: Node, executor, msg_type, make, handle, raw: bool, n: int) -> float:
    """Mean wall time (us) of publish(make(i)) until its callback ran handle() on it."""
    topic = f"bench_{msg_type.__name__}_{'raw' if raw else 'typed'}"
    got = [0]

    def callback(msg) -> None:
        handle(msg)
        got[0] += 1

    pub = node.create_publisher(msg_type, topic, names.LOOP_QOS)
    sub = node.create_subscription(msg_type, topic, callback, names.LOOP_QOS, raw=raw)
    try:
        spin_until(executor, lambda: pub.get_subscription_count() > 0, 5.0)
        for warm in (True, False):
            count = n // 10 if warm else n
            got[0] = 0
            t0 = time.perf_counter_ns()
            for i in range(count):
                pub.publish(make(i))
                while got[0] <= i:
                    executor.spin_once(timeout_sec=0.1)
            elapsed = time.perf_counter_ns() - t0
        return elapsed / n / 1e3
    finally:
        node.destroy_subscription(sub)
        node.destroy_publisher(pub)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--messages", type=int, default=5000, help="messages per case (default 5000)")
    args = parser.parse_args()
    ctx = Context()
    rclpy.init(context=ctx, args=[])
    node = Node(f"bench_messages_{uuid.uuid4().hex[:8]}", context=ctx)
    executor = make_executor("events", ctx)
    executor.add_node(node)
    codec = cdr.JointStateCodec([JOINT], cdr.ARRAYS)
    typed = JointState(name=[JOINT], position=[0.0], velocity=[0.0], effort=[0.0])

    def typed_state(i: int) -> JointState:
        typed.header.stamp.nanosec = i
        typed.position[0] = 1e-3 * i
        return typed

    def read_typed(msg: JointState) -> None:
        (msg.header.stamp.nanosec, msg.position[0], msg.velocity[0], msg.effort[0])

    command = Float64()

    def typed_command(i: int) -> Float64:
        command.data = 1e-3 * i
        return command

    cases = [
        ("JointState, typed", JointState, typed_state, read_typed, False),
        ("JointState, serialized (cdr)", JointState, lambda i: codec.pack(0, i, "", (1e-3 * i, 0.0, 0.0)),
         codec.unpack, True),
        ("Float64, typed", Float64, typed_command, lambda msg: msg.data, False),
        ("Float64, serialized (cdr)", Float64, lambda i: cdr.encode_float64(1e-3 * i), cdr.decode_float64, True),
    ]
    print(f"bench_messages: {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}, "
          f"{args.messages} messages per case, EventsExecutor, one process")
    print("publish + take + read, per message:")
    try:
        for title, msg_type, make, handle, raw in cases:
            us = round_trips(node, executor, msg_type, make, handle, raw, args.messages)
            print(f"  {title:30s} {us:7.1f} us")
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        ctx.try_shutdown()
    data = serialize_message(typed_state(7))
    raw_command = cdr.encode_float64(0.5)
    calls = [
        ("rclpy serialize_message(JointState)", lambda: serialize_message(typed)),
        ("cdr JointStateCodec.pack", lambda: codec.pack(0, 7, "", (0.1, 0.2, 0.3))),
        ("rclpy deserialize_message(JointState)", lambda: deserialize_message(data, JointState)),
        ("cdr JointStateCodec.unpack", lambda: codec.unpack(data)),
        ("cdr decode_joint_state (general path)", lambda: cdr.decode_joint_state(data)),
        ("rclpy deserialize_message(Float64)", lambda: deserialize_message(raw_command, Float64)),
        ("cdr decode_float64", lambda: cdr.decode_float64(raw_command)),
    ]
    print("encode / decode alone, per call (best of 5):")
    for title, call in calls:
        us = min(timeit.repeat(call, number=20_000, repeat=5)) / 20_000 * 1e6
        print(f"  {title:38s} {us:6.2f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
