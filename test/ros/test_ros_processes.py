"""The three executables as three processes, started in reverse order with default parameters."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.node_parameters import ControllerNodeParameters

REPO_ROOT = Path(__file__).resolve().parents[2]
MODULES = ("circhyd_ros.ros.controller_node", "circhyd_ros.ros.filter_node", "circhyd_ros.ros.plant_node")


def test_three_processes_exchange_data_and_stop_on_sigint(ros):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    env["PYTHONUNBUFFERED"] = "1"
    procs = [subprocess.Popen([sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={ros.namespace}"],
                              cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
             for module in MODULES]
    try:
        states, commands = [], []
        ros.probe.create_subscription(JointState, names.JOINT_STATES, states.append, names.LOOP_QOS)
        ros.probe.create_subscription(Float64, names.VALVE_COMMAND, commands.append, names.LOOP_QOS)
        flowing = ros.spin_until(lambda: len(states) >= 200 and len(commands) >= 200, timeout=30.0)
        assert flowing, f"joint_states {len(states)}, valve_command {len(commands)} messages"
        stamps = [names.stamp_to_ns(m.header.stamp) for m in states[-100:]]
        assert all(b - a == 1_000_000 for a, b in zip(stamps, stamps[1:]) if b - a < 5_000_000)
        assert all(abs(m.data) <= ControllerNodeParameters().valve_limit for m in commands)
    finally:
        for proc in procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        outputs = []
        for proc in procs:
            try:
                outputs.append(proc.communicate(timeout=15)[0])
            except subprocess.TimeoutExpired:
                proc.kill()
                outputs.append(proc.communicate()[0])
    for module, proc, out in zip(MODULES, procs, outputs):
        assert proc.returncode == 0, f"{module} exited {proc.returncode}:\n{out}"
