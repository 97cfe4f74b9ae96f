"""Node executables as processes for the benchmarks: waiting for their log lines, reading their final counters."""
from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path


def wait_for_lines(procs: dict[str, subprocess.Popen], logs: dict[str, Path], markers: dict[str, str],
                   timeout: float) -> None:
    """Until each process ``name`` wrote ``markers[name]`` to ``logs[name]`` (a loaded machine
    takes seconds to import rclpy); RuntimeError if one exits first or ``timeout`` s pass."""
    deadline = time.monotonic() + timeout
    waiting = set(markers)
    while waiting:
        for name in list(waiting):
            if markers[name] in logs[name].read_text(errors="replace"):
                waiting.discard(name)
            elif procs[name].poll() is not None:
                raise RuntimeError(f"{name} exited {procs[name].returncode}: {logs[name].read_text()[-2000:]}")
        if waiting and time.monotonic() > deadline:
            raise RuntimeError(f"not ready within {timeout:g} s: {', '.join(sorted(waiting))}")
        time.sleep(0.1)


def final_counters(log: Path) -> dict:
    """The ``final counters: {...}`` a node logs at shutdown (empty if it did not)."""
    for line in reversed(log.read_text(errors="replace").splitlines()):
        if "final counters: " in line:
            return json.loads(line.split("final counters: ", 1)[1])
    return {}
