"""Shutdown of the three executables, many times over: never a traceback, never a spurious error.

Each cycle starts plant_sim, angle_filter and controller as processes (real time, the loop
running), waits until each has logged that it is ready and the loop has run a while, then sends
SIGINT to all three at once. Before the nodes handled SIGINT themselves (runtime.StopSignals),
rclpy's handler shut the context down under a running callback: in 30 such cycles 7 printed a
``[FATAL] ... publisher's context is invalid`` line, 3 counted a ``rejected.internal_error``, and
all 30 printed "Failed to publish log message to rosout".
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
NODES = {"plant_sim": "circhyd_ros.ros.plant_node", "angle_filter": "circhyd_ros.ros.filter_node",
         "controller": "circhyd_ros.ros.controller_node"}
CYCLES = 12
#: What must never appear in a node's output at shutdown.
BAD = ("Traceback", "FATAL", "context is invalid", "Failed to publish")


def _final_counters(output: str) -> dict:
    line = next((ln for ln in output.splitlines() if "final counters: " in ln), None)
    assert line is not None, output[-2000:]
    return json.loads(line.split("final counters: ", 1)[1])


def _cycle(tmp_path: Path, i: int) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO_ROOT), os.environ.get("PYTHONPATH")])))
    logs = {name: tmp_path / f"{i}_{name}.log" for name in NODES}
    procs = {name: subprocess.Popen([sys.executable, "-m", module], cwd=REPO_ROOT, env=env,
                                    stdout=logs[name].open("w"), stderr=subprocess.STDOUT)
             for name, module in NODES.items()}
    try:
        deadline = time.monotonic() + 30.0
        while not all(f"{name} ready" in logs[name].read_text() for name in NODES):
            assert time.monotonic() < deadline, {n: logs[n].read_text()[-1000:] for n in NODES}
            time.sleep(0.05)
        time.sleep(2.5 + 0.1 * (i % 5))            # the loop runs; the signal comes at varying phases
        for proc in procs.values():
            proc.send_signal(signal.SIGINT)
        codes = {name: proc.wait(timeout=30) for name, proc in procs.items()}
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
    outputs = {name: logs[name].read_text() for name in NODES}
    assert codes == dict.fromkeys(NODES, 0), (codes, outputs)
    return outputs


def test_repeated_sigint_shutdowns_are_clean(tmp_path):
    running = 0
    for i in range(CYCLES):
        outputs = _cycle(tmp_path, i)
        for name, text in outputs.items():
            bad = [ln for ln in text.splitlines() if any(b in ln for b in BAD)]
            assert not bad, (i, name, bad[:5])
            counters = _final_counters(text)
            assert counters.get("rejected.internal_error", 0) == 0, (i, name, counters)
        running += int(_final_counters(outputs["plant_sim"])["answers"]) > 100
    assert running >= CYCLES // 2, f"the loop ran in only {running} of {CYCLES} cycles (discovery too slow?)"
