#!/usr/bin/env python3
"""When each node's topics start in a recording of a real-time graph started at once: prints, never asserts.

Each trial starts the recorder (every topic of a fresh namespace) and plant_sim (real time),
angle_filter and controller as four processes at the same instant, as ``launch/hip.launch.py
record:=true`` does, lets them run ``--run`` s and stops them.  Per node it prints, in ms after
both that node and the recorder logged "ready" (its publishers exist, the recorder spins): when
the recorder subscribed to the node's first topic (its "subscribed to" line: the publisher seen
in the recorder's ROS graph) and when the first message of that node's topics was logged.  A gap in the first figure is discovery
(DDS participant discovery between the two processes), a gap between the two is matching.
``--arm``: the controller starts with autostart false and the recorder arms it (``arm:=controller``,
as ``record:=true`` launches them); each trial also prints when it was activated and whether the
file holds the reference from its t = 0 sample (the control recorded from its first sample).

Run: ``./tools/env.sh python benchmarks/bench_recorder_start.py [--trials 7] [--arm]`` (choose a ROS_DOMAIN_ID).
"""
from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
import uuid
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO_ROOT))

from circhyd_ros.bag.decode import message_decoder  # noqa: E402
from circhyd_ros.bag.reader import BagReader  # noqa: E402
from circhyd_ros.core.params import ReferenceParameters  # noqa: E402
from circhyd_ros.core.reference import trajectory_from_params  # noqa: E402
from circhyd_ros.topics import DISARMED_TOPICS, REFERENCE  # noqa: E402
from node_processes import wait_for_lines  # noqa: E402

NODES = {"plant_node": ("plant_sim ready", ("measured_joint_states", "plant/ground_truth")),
         "filter_node": ("angle_filter ready", ("joint_states",)),
         "controller_node": ("controller ready", ("valve_command", "controller/diagnostics", "reference"))}
STAMP = re.compile(r"\[(\d+\.\d+)\]")
ACTIVATED = "arm: controller activated"


def _log_time(log: str, marker: str) -> float | None:
    for line in log.splitlines():
        if marker in line:
            m = STAMP.search(line)
            return float(m.group(1)) if m else None
    return None


def control_recorded(first: dict[str, tuple[int, object]], ns: str) -> tuple[bool, bool]:
    """From each topic's first (log_time, message) in a recording: (the first ``reference`` is the
    trajectory's t = 0 sample, every topic of DISARMED_TOPICS has a message logged before it):
    the control recorded from its first sample."""
    if f"{ns}/{REFERENCE}" not in first:
        return False, False
    t_ref, msg = first[f"{ns}/{REFERENCE}"]
    ref = message_decoder(msg.channel)(msg.data)
    start = trajectory_from_params(ReferenceParameters()).sample(0.0)
    at_zero = (list(ref.position), list(ref.velocity), list(ref.effort)) == (
        [start.angle], [start.velocity], [start.acceleration])
    return at_zero, all(first.get(f"{ns}/{t}", (t_ref,))[0] < t_ref for t in DISARMED_TOPICS)


def trial(workdir: Path, run: float, arm: bool = False, recorder_delay: float = 0.0) -> dict[str, tuple[float, ...]]:
    """{node: (ms from ready to subscribed, ms from ready to first message logged)} and
    ``"control"``: (ms from ready to the controller's activation by the recorder, nan without
    ``arm``; the reference recorded from t = 0 (1/0); every disarmed-loop topic logged before it
    (1/0)).  ``recorder_delay``: the recorder starts that long after the loop's nodes are up."""
    ns = f"/s_{uuid.uuid4().hex[:8]}"
    env = dict(os.environ, PYTHONUNBUFFERED="1",
               PYTHONPATH=os.pathsep.join([str(REPO_ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    bag = workdir / ns.strip("/")
    cmds = {name: [] for name in NODES}
    cmds["recorder_node"] = ["-p", f"path:={bag}", "-p", f"namespace:={ns}"] + (["-p", "arm:=controller"] if arm
                                                                                 else [])
    if arm:
        cmds["controller_node"] = ["-p", "autostart:=false"]
    markers = {name: marker for name, (marker, _) in NODES.items()} | {"recorder_node": "recording "}
    logs, procs = {}, {}
    for name, args in cmds.items():
        if name == "recorder_node" and recorder_delay:
            wait_for_lines(procs, logs, {n: markers[n] for n in procs if not (arm and n == "controller_node")}, 90.0)
            time.sleep(recorder_delay)
        logs[name] = workdir / f"{ns.strip('/')}_{name}.log"
        with open(logs[name], "w") as out:
            procs[name] = subprocess.Popen([sys.executable, "-m", f"circhyd_ros.ros.{name}", "--ros-args",
                                            "-r", f"__ns:={ns}", *args], env=env, cwd=REPO_ROOT,
                                           stdout=out, stderr=subprocess.STDOUT)
    wait_for_lines(procs, logs, markers | ({"recorder_node": ACTIVATED} if arm else {}), 90.0)
    time.sleep(run)
    for name in ["plant_node", "filter_node", "controller_node", "recorder_node"]:
        procs[name].send_signal(signal.SIGINT)
        try:
            procs[name].wait(30)
        except subprocess.TimeoutExpired:
            procs[name].kill()
    text = {name: log.read_text(errors="replace") for name, log in logs.items()}
    first: dict[str, tuple[int, object]] = {}
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise RuntimeError(f"no recording in {bag}: {text['recorder_node'][-2000:]}")
    for m in BagReader(files[0]).messages():
        first.setdefault(m.topic, (m.log_time, m))
    out = {}
    recorder_ready = _log_time(text["recorder_node"], "recording ")
    for name, (marker, topics) in NODES.items():
        node_ready = _log_time(text[name], marker)
        ready = max(node_ready, recorder_ready) if node_ready and recorder_ready else None
        subscribed = min((_log_time(text["recorder_node"], f"subscribed to {ns}/{t} ") or float("inf")
                          for t in topics))
        logged = min((first.get(f"{ns}/{t}", (float("inf"),))[0] / 1e9 for t in topics))
        out[name] = ((subscribed - ready) * 1e3, (logged - ready) * 1e3) if ready else (float("nan"),) * 2
    ready = max(_log_time(text[name], marker) for name, marker in markers.items() if name != "controller_node")
    activated = _log_time(text["recorder_node"], ACTIVATED) if arm else None
    out["control"] = ((activated - ready) * 1e3 if activated else float("nan"),
                      *map(float, control_recorded(first, ns)))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=7)
    parser.add_argument("--run", type=float, default=8.0, help="seconds each trial runs")
    parser.add_argument("--arm", action="store_true",
                        help="the recorder arms the controller (autostart false) once it records the loop")
    args = parser.parse_args()
    print(f"bench_recorder_start: {args.trials} trials, recorder + plant (real time) + filter + controller started "
          f"at once; ms after the node and the recorder were both ready: recorder subscribed / first message logged"
          + ("; ms to the controller's activation by the recorder" if args.arm else "")
          + "; whether the file holds the reference from t = 0 and the loop's topics before it"
          + f" (ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'unset')})")
    with tempfile.TemporaryDirectory(prefix="bench_recorder_start_") as tmp:
        for i in range(1, args.trials + 1):
            row = trial(Path(tmp), args.run, args.arm)
            activated, at_zero, before = row.pop("control")
            print(f"  trial {i}: " + "; ".join(f"{n.split('_')[0]} {a:.0f} / {b:.0f}" for n, (a, b) in row.items())
                  + (f"; activated {activated:.0f}" if args.arm else "")
                  + f"; reference from t = 0: {'yes' if at_zero else 'NO'}, "
                    f"loop before it: {'yes' if before else 'NO'}",
                  flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
