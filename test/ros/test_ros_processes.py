"""The three executables as three processes, started in reverse order: with default parameters
(real time), and in lock-step (the plant with ``lockstep:=true``, the others on sim time)."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64

from circhyd_ros.ros import interfaces as names
from circhyd_ros.core.params import PlantParameters

REPO_ROOT = Path(__file__).resolve().parents[2]
MODULES = ("circhyd_ros.ros.controller_node", "circhyd_ros.ros.filter_node", "circhyd_ros.ros.plant_node")
PLANT, CONTROLLER = MODULES[-1], MODULES[0]
#: Per mode: extra --ros-args of the plant and of the other two, and the start order. In lock-step
#: the controller comes a second after the others, when the plant could already have started
#: without it (it must wait for the loop to be up: see plant_node).
MODES = {"real time": ([], [], MODULES),
         "lock-step": (["-p", "lockstep:=true"], ["-p", "use_sim_time:=true"], MODULES[::-1])}


@pytest.mark.parametrize("mode", MODES)
def test_three_processes_exchange_data_and_stop_on_sigint(ros, mode):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    env["PYTHONUNBUFFERED"] = "1"
    plant_args, node_args, order = MODES[mode]
    procs = []
    for module in order:
        if mode == "lock-step" and module == CONTROLLER:
            ros.spin_for(1.0)
        procs.append(subprocess.Popen([sys.executable, "-m", module, "--ros-args", "-r", f"__ns:={ros.namespace}",
                                       *(plant_args if module == PLANT else node_args)],
                                      cwd=REPO_ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                      text=True))
    try:
        states, commands = [], []
        ros.probe.create_subscription(JointState, names.JOINT_STATES, states.append, names.LOOP_QOS)
        ros.probe.create_subscription(Float64, names.VALVE_COMMAND, commands.append, names.LOOP_QOS)
        flowing = ros.spin_until(lambda: len(states) >= 200 and len(commands) >= 200, timeout=30.0)
        assert flowing, f"joint_states {len(states)}, valve_command {len(commands)} messages"
        stamps = [names.stamp_to_ns(m.header.stamp) for m in states[-100:]]
        # on the 1 ms grid, rising (the plant skips the samples of ticks a stall made it miss)
        assert all(b > a and (b - a) % 1_000_000 == 0 for a, b in zip(stamps, stamps[1:]))
        assert all(abs(m.data) <= PlantParameters().valve_limit for m in commands)
    finally:
        # One after the other, the plant first (in lock-step it would wait for answers): stopped at
        # the same instant, Fast DDS 2.14 can deadlock in a participant's teardown against a peer's
        # endpoints going away (see test_ros_faults.Graph.stop_all; the nodes bound it, exit 1).
        outputs = {}
        for proc in sorted(procs, key=lambda p: p.args[2] != PLANT):
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                outputs[proc.args[2]] = proc.communicate(timeout=20)[0]
            except subprocess.TimeoutExpired:
                proc.kill()
                outputs[proc.args[2]] = proc.communicate()[0]
    for proc in procs:
        module = proc.args[2]
        assert proc.returncode == 0, f"{module} exited {proc.returncode}:\n{outputs[module]}"
    if mode == "lock-step":       # the plant started once the whole loop was up: no sample waited
        plant_out = outputs[PLANT]
        assert "starting at t = 0" in plant_out and "(the loop is up)" in plant_out, plant_out
        assert '"lockstep_timeouts": 0' in plant_out, plant_out
