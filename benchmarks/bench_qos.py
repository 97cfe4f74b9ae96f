"""Message loss of a 1 kHz topic for the QoS choices of the loop: prints, never asserts.

    ./tools/env.sh python benchmarks/bench_qos.py [--seconds 20]

A publisher process sends sensor_msgs/JointState at 1 kHz (wall timer, EventsExecutor) and a
subscriber process counts what arrives, once per QoS profile: reliable keep-last 10 (the loop's
choice, circhyd_ros.ros.interfaces.LOOP_QOS), reliable keep-last 1, best-effort keep-last 1 and
best-effort keep-last 10.  Each message carries its sequence number, so loss is counted exactly.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import uuid

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"

PROFILES = {
    "reliable, keep-last 10": ("reliable", 10),
    "reliable, keep-last 1": ("reliable", 1),
    "best effort, keep-last 1": ("best_effort", 1),
    "best effort, keep-last 10": ("best_effort", 10),
}


def qos(reliability: str, depth: int):
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliability == "reliable"
                      else ReliabilityPolicy.BEST_EFFORT)


def run_role(role: str, topic: str, reliability: str, depth: int, seconds: float) -> None:
    """One process: 'pub' publishes seconds * 1000 messages, 'sub' counts them."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node(f"qos_{role}_{uuid.uuid4().hex[:6]}")
    ex = EventsExecutor()
    ex.add_node(node)
    profile = qos(reliability, depth)
    if role == "pub":
        pub = node.create_publisher(JointState, topic, profile)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.01)
        time.sleep(0.5)
        msg = JointState(name=["hip_joint"], position=[0.0])
        count = [0]
        total = int(seconds * 1000)

        def tick():
            if count[0] < total:
                msg.header.frame_id = str(count[0])
                pub.publish(msg)
                count[0] += 1
        node.create_timer(1e-3, tick)
        while count[0] < total:
            ex.spin_once(timeout_sec=0.1)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        print(count[0], flush=True)
    else:
        seen = set()
        node.create_subscription(JointState, topic, lambda m: seen.add(int(m.header.frame_id)), profile)
        end = time.monotonic() + seconds + 15.0
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.1)
            if len(seen) >= int(seconds * 1000):
                break
        print(len(seen), flush=True)
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--role", choices=("pub", "sub"), help=argparse.SUPPRESS)
    parser.add_argument("--topic", help=argparse.SUPPRESS)
    parser.add_argument("--reliability", help=argparse.SUPPRESS)
    parser.add_argument("--depth", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        run_role(args.role, args.topic, args.reliability, args.depth, args.seconds)
        return
    print(f"{'QoS':<28} {'sent':>7} {'received':>9} {'lost %':>7}")
    for label, (reliability, depth) in PROFILES.items():
        topic = f"/bench_qos_{uuid.uuid4().hex[:8]}"
        common = [sys.executable, __file__, "--topic", topic, "--reliability", reliability,
                  "--depth", str(depth), "--seconds", str(args.seconds)]
        sub = subprocess.Popen(common + ["--role", "sub"], stdout=subprocess.PIPE, text=True)
        pub = subprocess.Popen(common + ["--role", "pub"], stdout=subprocess.PIPE, text=True)
        sent = int(pub.communicate(timeout=args.seconds + 60)[0].split()[-1])
        received = int(sub.communicate(timeout=args.seconds + 60)[0].split()[-1])
        print(f"{label:<28} {sent:7d} {received:9d} {100.0 * (sent - received) / sent:7.2f}")


if __name__ == "__main__":
    main()
