#!/usr/bin/env python3
"""The real-time loop across a network link: plant and filter on one "machine", the controller on another.

Two Linux network namespaces joined by a veth pair stand for two machines: ``A`` (plant_sim,
angle_filter and a recorder of ``A``'s view) and ``B`` (controller), each holding only ``lo``
and its end of the veth (``10.203.0.1/30`` and ``10.203.0.2/30``), no route anywhere else, so
DDS can discover and talk only across that link (``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``, the
other end as ``ROS_STATIC_PEERS``, UDPv4 only: no shared memory between the two).  Each node is
its own process (``ip netns exec``).  Prints, from the plant's final counters, the samples
answered in time, the command latency p99 and the samples lost across the link; with
``--drop-at T`` the link goes down for ``--drop-for`` s at T s.  Needs root (``ip netns``).

Run: ``sudo ./tools/env.sh python benchmarks/bench_two_machines.py [--duration 10] [--drop-at 4]``.
"""
from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from node_processes import final_counters, wait_for_lines

REPO_ROOT = Path(__file__).resolve().parents[1]
SUBNET = ("10.203.0.1", "10.203.0.2")
PREFIX = 30
#: Node executables per machine (module, its --ros-args).
MACHINE_A = (("circhyd_ros.ros.plant_node", []), ("circhyd_ros.ros.filter_node", []))
MACHINE_B = (("circhyd_ros.ros.controller_node", []),)
RECORDED = ("plant/ground_truth", "valve_command", "controller/diagnostics")
#: What each node logs once it is built (then it spins), and how long to wait for all of them.
READY = {"plant_node": "plant_sim ready", "filter_node": "angle_filter ready", "controller_node": "controller ready",
         "recorder_node": "recording "}
READY_TIMEOUT = 90.0
#: Seconds for discovery across the link once every node is up, before the measurement starts.
SETTLE = 4.0


class NetnsUnavailable(RuntimeError):
    """``ip netns`` / veth cannot be set up here (not root, no iproute2, no namespaces)."""


def _ip(*args: str, netns: str | None = None) -> None:
    cmd = ["ip", *(["-n", netns] if netns else []), *args]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=20)
    except FileNotFoundError:
        raise NetnsUnavailable("the ip command (iproute2) is not installed") from None
    if done.returncode != 0:
        raise NetnsUnavailable(f"{' '.join(cmd)}: {done.stderr.strip() or done.returncode}")


@dataclass
class TwoMachines:
    """Namespaces ``A`` and ``B`` joined by a veth pair; :meth:`close` removes them (idempotent)."""

    tag: str = field(default_factory=lambda: f"{os.getpid() % 100000}")
    names: tuple[str, str] = ()
    links: tuple[str, str] = ()
    _made: list = field(default_factory=list)

    def __post_init__(self):
        self.names = (f"circhyd_a_{self.tag}", f"circhyd_b_{self.tag}")
        self.links = (f"chva{self.tag}", f"chvb{self.tag}")

    def open(self) -> "TwoMachines":
        try:
            for ns in self.names:
                _ip("netns", "add", ns)
                self._made.append(ns)
            _ip("link", "add", self.links[0], "netns", self.names[0], "type", "veth",
                "peer", "name", self.links[1], "netns", self.names[1])
            for ns, link, address in zip(self.names, self.links, SUBNET):
                _ip("link", "set", "lo", "up", netns=ns)
                _ip("addr", "add", f"{address}/{PREFIX}", "dev", link, netns=ns)
                _ip("link", "set", link, "up", netns=ns)
                _ip("route", "add", "224.0.0.0/4", "dev", link, netns=ns)     # DDS multicast: on the veth only
        except NetnsUnavailable:
            self.close()
            raise
        return self

    def close(self) -> None:
        while self._made:                           # deleting a namespace deletes its veth end (and the pair)
            ns = self._made.pop()
            subprocess.run(["ip", "netns", "delete", ns], capture_output=True, timeout=20)

    def __enter__(self):
        return self.open()

    def __exit__(self, *exc):
        self.close()

    def link(self, up: bool) -> None:
        """Machine A's end of the link up or down (``ip link set ... down``: the cable pulled)."""
        _ip("link", "set", self.links[0], "up" if up else "down", netns=self.names[0])

    def env(self, machine: int) -> dict[str, str]:
        env = dict(os.environ)
        env.update({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": SUBNET[1 - machine],
                    "FASTDDS_BUILTIN_TRANSPORTS": "UDPv4", "PYTHONUNBUFFERED": "1",
                    "PYTHONPATH": os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])})
        return env

    def start(self, machine: int, module: str, args, log: Path) -> subprocess.Popen:
        """``python -m module --ros-args ...`` on ``machine`` (0: A, 1: B), output to ``log``."""
        out = open(log, "w")
        try:
            return subprocess.Popen(["ip", "netns", "exec", self.names[machine], sys.executable, "-m", module,
                                     "--ros-args", *args], cwd=REPO_ROOT, env=self.env(machine),
                                    stdout=out, stderr=subprocess.STDOUT)
        finally:
            out.close()


@dataclass
class LoopRun:
    """What :func:`run_loop` saw: the plant's and controller's final counters, the recording
    (machine A's view, log_time on the system clock), and the wall times (ns) between which the
    link was down for sure."""

    plant: dict
    controller: dict
    recording: Path
    down_ns: int | None
    up_ns: int | None
    logs: dict[str, Path]
    exit_codes: dict[str, int]


def run_loop(machines: TwoMachines, workdir: Path, duration: float, drop_at: float | None = None,
             drop_for: float = 1.0, settle: float = SETTLE) -> LoopRun:
    """Start the nodes, let discovery settle, run ``duration`` s (the link down for ``drop_for`` s at
    ``drop_at`` s), stop them one after the other (plant first); what happened."""
    workdir.mkdir(parents=True, exist_ok=True)
    recording = workdir / "run.mcap"
    nodes = [(0, m, a) for m, a in MACHINE_A] + [(1, m, a) for m, a in MACHINE_B]
    nodes.append((0, "circhyd_ros.ros.recorder_node", ["-p", f"path:={recording}", "-p", "overwrite:=true",
                                                       "-p", f"topics:=[{','.join(RECORDED)}]"]))
    procs: dict[str, subprocess.Popen] = {}
    logs: dict[str, Path] = {}
    down_ns = up_ns = None
    try:
        for machine, module, args in nodes[::-1]:                 # the plant last: the loop is up when it ticks
            name = module.rsplit(".", 1)[1]
            logs[name] = workdir / f"{name}.log"
            procs[name] = machines.start(machine, module, args, logs[name])
        wait_for_lines(procs, logs, {name: READY[name] for name in procs}, READY_TIMEOUT)
        time.sleep(settle)
        start = time.monotonic()
        if drop_at is not None:
            time.sleep(drop_at)
            machines.link(False)
            down_ns = time.time_ns()                              # the link is down from here...
            time.sleep(drop_for)
            up_ns = time.time_ns()                                # ...to here
            machines.link(True)
        time.sleep(max(0.0, duration - (time.monotonic() - start)))
    finally:
        if drop_at is not None:
            machines.link(True)
        codes = {}
        for name in ["plant_node"] + [n for n in procs if n != "plant_node"]:
            proc = procs.get(name)
            if proc is None:
                continue
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
            try:
                codes[name] = proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                proc.kill()
                codes[name] = proc.wait()
    return LoopRun(final_counters(logs["plant_node"]), final_counters(logs["controller_node"]), recording,
                   down_ns, up_ns, logs, codes)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=10.0, help="seconds measured (after discovery settled)")
    parser.add_argument("--drop-at", type=float, default=None, help="take the link down at this second")
    parser.add_argument("--drop-for", type=float, default=1.0, help="seconds the link stays down")
    parser.add_argument("--workdir", type=Path, default=Path("/tmp/bench_two_machines"))
    args = parser.parse_args()
    try:
        with TwoMachines() as machines:
            run = run_loop(machines, args.workdir, args.duration, args.drop_at, args.drop_for)
    except NetnsUnavailable as exc:
        print(f"bench_two_machines: cannot build the two namespaces: {exc}", file=sys.stderr)
        return 1
    p = run.plant
    if not p:
        print(f"bench_two_machines: the plant logged no final counters (see {run.logs['plant_node']})",
              file=sys.stderr)
        return 1
    lost = p["late"] - p["extra"]          # samples run without their answer, less the answers that came late
    print(f"bench_two_machines: plant+filter in {machines.names[0]}, controller in {machines.names[1]}, "
          f"veth {SUBNET[0]}/{PREFIX} <-> {SUBNET[1]}/{PREFIX}, {args.duration:g} s"
          + (f", link down {args.drop_for:g} s at {args.drop_at:g} s" if args.drop_at is not None else ""))
    print(f"  samples {p['samples']}, in time {p['in_time']} ({100 * p['in_time_fraction']:.2f} %), "
          f"late {p['late']}, lost across the link {lost} ({100 * lost / max(p['samples'], 1):.2f} %: never "
          f"answered), skipped {p['skipped']} (ticks this process missed)")
    print(f"  command latency p50 {p['latency_p50_us']:.0f} us, p99 {p['latency_p99_us']:.0f} us "
          f"(plant: measured_joint_states out -> valve_command back; over the plant's whole run, startup included)")
    print(f"  plant watchdog: trips {p.get('watchdog_trips')}, resumes {p.get('watchdog_resumes')}; "
          f"exit codes {run.exit_codes}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
