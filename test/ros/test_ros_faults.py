"""Fault injection on the real-time graph: plant, filter, controller and recorder as four processes.

Each test kills, restarts, starves or attacks part of the graph and asserts the documented
outcome: a safe (null) valve command within the watchdog time, recovery, the counters on
``/diagnostics``, and that the recorder lost nothing that was published.  Time bounds are the
watchdog time plus a generous :data:`MARGIN` (the machine is shared); everything else is
asserted on counters, states and orders.

The topics the test compares with the recording (valve_command, measured_joint_states,
plant/ground_truth) get a writer history of 1000 (``qos_overrides``) instead of the default 10: a
CPU-starved reader of a keep-last-10 writer can lose samples at 1 kHz, and on this shared machine
the starved reader is the test process itself; the deep history makes the test's own copy
complete, so that what is compared is the recorder's pipeline, not the test's.
"""
from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.core.params import PlantParameters
from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.health import StampSequence, status_values
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME, ControllerNodeParameters, PlantNodeParameters
from circhyd_ros.ros.recorder_node import NODE_NAME as RECORDER_NODE_NAME

REPO_ROOT = Path(__file__).resolve().parents[2]
MARGIN = 1.5                         # s, on top of a watchdog time, for a loaded machine (typically 0.01-0.05 s)
ESTIMATE_TIMEOUT = ControllerNodeParameters().estimate_timeout
COMMAND_TIMEOUT = PlantNodeParameters().command_timeout
LIMIT = PlantParameters().valve_limit
JOINT = DEFAULT_JOINT_NAME
DIAG_PERIOD = 0.2
MODULES = {"plant": "circhyd_ros.ros.plant_node", "filter": "circhyd_ros.ros.filter_node",
           "controller": "circhyd_ros.ros.controller_node", "recorder": "circhyd_ros.ros.recorder_node"}
NODE_NAMES = {"plant": "plant_sim", "filter": "angle_filter", "controller": "controller"}
READER_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
WRITER_DEPTH = 1000

pytestmark = pytest.mark.ros


def _env() -> dict:
    env = dict(os.environ)          # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_DOMAIN_ID from conftest
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    env["PYTHONPATH"] = os.pathsep.join([str(REPO_ROOT)] + [p for p in [env.get("PYTHONPATH")] if p])
    env["PYTHONUNBUFFERED"] = "1"
    return env


class Graph:
    """The four processes of one test, in the test's namespace, with their logs in tmp_path."""

    def __init__(self, ros, tmp_path: Path, extra: dict[str, list[str]] | None = None):
        self.ros = ros
        self.ns = ros.namespace
        self.tmp = tmp_path
        self.extra = extra or {}
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, list[Path]] = {}
        self.bag = tmp_path / "run.mcap"
        self.hung: set[str] = set()       # roles that did not exit within 20 s of SIGINT

    def start(self, role: str) -> None:
        args = ["--ros-args", "-r", f"__ns:={self.ns}"]
        deep = {"plant": (names.MEASURED_JOINT_STATES, names.GROUND_TRUTH), "controller": (names.VALVE_COMMAND,)}
        for topic in deep.get(role, ()):
            args += ["-p", f"qos_overrides.{self.ns}/{topic}.publisher.depth:={WRITER_DEPTH}"]
        if role == "recorder":
            args += ["-p", f"path:={self.bag}", "-p", f"namespace:={self.ns}", "-p", "overwrite:=true"]
        else:
            args += ["-p", f"diagnostics_period:={DIAG_PERIOD}"]
        args += self.extra.get(role, [])
        log = self.tmp / f"{role}.{len(self.logs.get(role, []))}.log"
        self.logs.setdefault(role, []).append(log)
        with open(log, "w") as out:
            self.procs[role] = subprocess.Popen([sys.executable, "-X", "faulthandler", "-m", MODULES[role], *args],
                                                cwd=REPO_ROOT,
                                                env=_env(), stdout=out, stderr=subprocess.STDOUT)

    def start_all(self) -> None:
        for role in ("recorder", "controller", "filter", "plant"):
            self.start(role)

    def kill(self, role: str) -> float:
        """SIGKILL ``role``; the monotonic time of the kill."""
        proc = self.procs.pop(role)
        proc.kill()
        t = time.monotonic()
        spin_until(self.ros, lambda: proc.poll() is not None, 10.0, every=0.01)     # the probe keeps reading meanwhile
        return t

    def stop(self, *roles: str) -> dict[str, int]:
        """SIGINT ``roles`` and spin (the probe keeps reading) until they exited; their exit codes."""
        procs = {role: self.procs.pop(role) for role in roles if role in self.procs}
        for proc in procs.values():
            proc.send_signal(signal.SIGINT)
        spin_until(self.ros, lambda: all(p.poll() is not None for p in procs.values()), 20.0, every=0.01)
        for role, proc in procs.items():
            if proc.poll() is None:          # hung: the Python stacks into its log (faulthandler)
                self.hung.add(role)
                proc.send_signal(signal.SIGABRT)
                try:
                    proc.wait(5)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        return {role: proc.returncode for role, proc in procs.items()}

    def stop_all(self) -> dict[str, int]:
        """Nodes first (SIGINT), then, with their last messages drained, the recorder.

        One node after the other: stopped at the same instant, a node's participant teardown can
        meet a peer's endpoints going away, and Fast DDS 2.14 can deadlock there (rmw's
        destroy_participant in DomainParticipant::set_listener against a discovery thread in
        onWriterDiscovery; seen about once in 50 runs of this file). The nodes bound that with
        runtime.bounded_teardown (exit 1 and the stacks); what is tested here is the nodes."""
        codes: dict[str, int] = {}
        for role in ("controller", "filter", "plant"):
            codes.update(self.stop(role))
        self.ros.spin_for(0.3)
        codes.update(self.stop("recorder"))
        return codes

    def output(self, role: str) -> str:
        return "\n".join(p.read_text() for p in self.logs.get(role, []))

    def alive(self) -> bool:
        return all(p.poll() is None for p in self.procs.values())

    def close(self) -> None:
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        self.procs.clear()


class Probe:
    """The test's subscriber: valve commands (and ground truth) raw with receipt times, /diagnostics."""

    def __init__(self, ros, *, ground_truth: bool = False):
        self.ros = ros
        self.commands: list[tuple[float, int, bytes]] = []    # monotonic, wall (the recorder's clock), bytes
        self.truth: list[tuple[float, bytes]] = []
        self.status: dict[str, list[tuple[float, DiagnosticStatus]]] = {}
        self._commands: list[tuple[float, int, float]] = []  # decoded, once
        self._decoded_upto = 0
        self._truth: list[tuple[float, dict[str, float]]] = []
        node = ros.probe
        node.create_subscription(Float64, names.VALVE_COMMAND, self._on_command, READER_QOS, raw=True)
        if ground_truth:
            node.create_subscription(Float64MultiArray, names.GROUND_TRUTH,
                                     lambda d: self.truth.append((time.monotonic(), d)), READER_QOS, raw=True)
        node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, self._on_diag, 100)

    def _on_command(self, data: bytes) -> None:
        self.commands.append((time.monotonic(), time.time_ns(), data))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = time.monotonic()
        for status in msg.status:
            if status.name.startswith(self.ros.namespace + "/"):
                self.status.setdefault(status.name.split("/")[-1].split(":")[0], []).append((now, status))

    def latest(self, node: str, since: float = -math.inf) -> tuple[DiagnosticStatus | None, dict[str, str]]:
        entries = [s for t, s in self.status.get(node, ()) if t >= since]
        if not entries:
            return None, {}
        return entries[-1], status_values(entries[-1])

    def value(self, node: str, key: str, since: float = -math.inf) -> str | None:
        return self.latest(node, since)[1].get(key)

    def _decoded(self) -> list[tuple[float, int, float]]:
        """The commands that decode as Float64 (a hostile writer's garbage bytes do not)."""
        for t, wall, d in self.commands[self._decoded_upto:]:
            value = _decode(d, Float64)
            if value is not None:
                self._commands.append((t, wall, value.data))
        self._decoded_upto = len(self.commands)
        return self._commands

    def commands_by_wall_time(self) -> list[tuple[int, float]]:
        return [(wall, u) for _, wall, u in self._decoded()]

    def command_values(self, since: float = -math.inf, until: float = math.inf) -> list[float]:
        return [u for t, _, u in self._decoded() if since <= t <= until]

    def first_command(self, predicate, since: float) -> float | None:
        return next((t for t, _, u in self._decoded() if t >= since and predicate(u)), None)

    def truth_rows(self, since: float = -math.inf) -> list[tuple[float, dict[str, float]]]:
        for t, d in self.truth[len(self._truth):]:
            self._truth.append((t, names.decode_labelled(deserialize_message(d, Float64MultiArray))))
        return [(t, row) for t, row in self._truth if t >= since]


def spin_until(ros, predicate, timeout: float, every: float = 0.05) -> bool:
    """Spin, evaluating ``predicate`` every ``every`` s only (it may be costly; the probe reads 2 kHz)."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() > deadline:
            return False
        check = min(time.monotonic() + every, deadline)
        while time.monotonic() < check:
            ros.executor.spin_once(timeout_sec=0.01)


def _decode(data: bytes, cls):
    """``data`` deserialized by rclpy, or None if it is no ``cls`` (garbage from the hostile writer)."""
    try:
        return deserialize_message(data, cls)
    except RuntimeError:               # rclpy's RMWError: "failed to deserialize ROS message"
        return None


def _read(path: Path, topic: str, cls) -> list:
    """The recorded messages of ``topic`` that decode as ``cls``."""
    decoded = (_decode(m.data, cls) for m in BagReader(path).messages([topic]))
    return [m for m in decoded if m is not None]


def _undecodable(path: Path, topic: str, cls) -> int:
    return sum(1 for m in BagReader(path).messages([topic]) if _decode(m.data, cls) is None)


def _stamp_index(ns: int) -> int:
    return round(ns / 1_000_000)


def _same_stream(seen: list, recorded: list) -> None:
    """Between the first and the last command both readers got, they got the same ones, in order.

    (Before it one reader may not have been matched yet; after it a SIGKILLed writer may have
    reached one reader only.)  Anchors are the non-null commands, unique floats in practice."""
    def once(stream):
        count: dict[float, int] = {}
        for u in stream:
            count[u] = count.get(u, 0) + 1
        return {u for u, n in count.items() if n == 1 and (not isinstance(u, float) or math.isfinite(u))}
    anchors = once(seen) & once(recorded)
    where = {u: i for i, u in enumerate(recorded) if u in anchors}
    common = [(i, where[u]) for i, u in enumerate(seen) if u in anchors]
    assert len(common) >= 10, f"only {len(common)} commands in common"
    assert all(b[1] > a[1] for a, b in zip(common, common[1:])), "the recording has the commands in another order"
    (s0, r0), (s1, r1) = common[0], common[-1]
    a, b = seen[s0:s1 + 1], recorded[r0:r1 + 1]
    assert len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b)), (
        f"{len(a)} commands seen but {len(b)} recorded between two commands both got")


def _assert_clean_exits(graph: Graph, codes: dict[str, int]) -> None:
    """Every process exited 0 after its SIGINT; else the failure shows each failed log's end in full."""
    failed = [role for role, code in codes.items() if code]
    if failed:
        pytest.fail(f"exit codes {codes}; hung after SIGINT (stopped with SIGABRT): {sorted(graph.hung) or 'none'}\n"
                    + "\n".join(f"--- end of the {role} log ---\n{graph.output(role)[-6000:]}" for role in failed),
                    pytrace=False)


def _final_counters(graph: Graph, role: str) -> dict:
    """The counters ``role``'s node logged at its (one) shutdown."""
    lines = [line for line in graph.output(role).splitlines() if "final counters: " in line]
    assert len(lines) == 1, f"{role} logged {len(lines)} final counters lines"
    return json.loads(lines[0].split("final counters: ", 1)[1])


def _missing(indices: list[int]) -> tuple[int, list[tuple[int, int]]]:
    """Samples missing between the first and the last of the sorted sample ``indices``, and the gaps."""
    gaps = [(a, b) for a, b in zip(indices, indices[1:]) if b != a + 1]
    return sum(b - a - 1 for a, b in gaps), gaps


def _assert_recording_complete(graph: Graph, probe: Probe, split_wall_ns: int | None = None) -> BagReader:
    """The file reads back whole; every sample the plant published is in it: a gap only where the
    plant skipped ticks in a stall of its process (never published; its final counters say how many);
    the valve commands the probe saw are the recorded ones (per controller process: ``split_wall_ns``
    is a wall time between a killed controller's last command and its successor's first)."""
    reader = BagReader(graph.bag)
    counts = reader.message_counts()
    assert reader.report.ok, reader.report.describe()
    ns = graph.ns
    skipped = _final_counters(graph, "plant")["skipped"]
    measured = [_stamp_index(names.stamp_to_ns(m.header.stamp))
                for m in _read(graph.bag, f"{ns}/{names.MEASURED_JOINT_STATES}", JointState)
                if list(m.name) == [JOINT] and len(m.position) == 1 and not m.velocity   # the plant's own
                and math.isfinite(m.position[0])]
    missing, gaps = _missing(measured)
    assert len(measured) > 500 and missing <= skipped, (
        f"the recording of measured_joint_states misses {missing} samples, the plant skipped {skipped}: "
        f"gaps {gaps[:5]}")
    truth = [names.decode_labelled(m) for m in _read(graph.bag, f"{ns}/{names.GROUND_TRUTH}", Float64MultiArray)]
    truth_k = [_stamp_index(int(d["stamp_sec"]) * 1_000_000_000 + int(d["stamp_nanosec"])) for d in truth]
    missing, gaps = _missing(truth_k)
    assert missing <= skipped, f"the recording of ground truth misses {missing} samples, the plant skipped {skipped}"
    recorded = [(m.log_time, value.data) for m in BagReader(graph.bag).messages([f"{ns}/{names.VALVE_COMMAND}"])
                if (value := _decode(m.data, Float64)) is not None]
    seen = probe.commands_by_wall_time()
    split = split_wall_ns if split_wall_ns is not None else math.inf
    for part in ((lambda t: t < split), (lambda t: t >= split)) if split_wall_ns is not None else (lambda t: True,):
        # The controller's commands only (finite, within the limit): a hostile writer's interleave
        # with them differs from reader to reader.
        _same_stream([u for t, u in seen if part(t) and abs(u) <= LIMIT],
                     [u for t, u in recorded if part(t) and abs(u) <= LIMIT])
    assert counts[names.DIAGNOSTICS] > 0
    assert "dropped (queue full)" not in graph.output("recorder"), graph.output("recorder")[-500:]
    return reader


@pytest.fixture
def graph(ros, tmp_path):
    g = Graph(ros, tmp_path)
    try:
        yield g
    finally:
        g.close()


def _wait_flowing(ros, graph: Graph, probe: Probe, commands: int = 300) -> None:
    """Until commands flow, both watchdogs are ok and every reader has been matched: the
    controller's valve_command by the plant, the recorder and the probe, measured_joint_states by
    the filter (or the test's relay) and the recorder (discovery between processes takes its time,
    and a fault injected before the recorder matched a writer would leave nothing to compare)."""
    ok = spin_until(ros, lambda: not graph.alive() or (
        len(probe.commands) >= commands and probe.value("controller", "watchdog") == "ok"
        and probe.value("plant_sim", "watchdog") == "ok" and probe.latest("angle_filter")[0] is not None
        and int(probe.value("controller", "subscribers") or 0) >= 3
        and int(probe.value("plant_sim", "subscribers") or 0) >= 2), 30.0)
    assert graph.alive(), {r: graph.output(r)[-2000:] for r in graph.procs}
    assert ok, f"{len(probe.commands)} commands; diagnostics from {sorted(probe.status)}"


# -- kill the filter ------------------------------------------------------------------------
def test_filter_killed_controller_nulls_within_its_watchdog_time_and_resumes_after_restart(ros, graph):
    probe = Probe(ros)
    graph.start_all()
    _wait_flowing(ros, graph, probe)
    t_kill = graph.kill("filter")
    assert spin_until(ros, lambda: probe.first_command(lambda u: u == 0.0, t_kill) is not None,
                          ESTIMATE_TIMEOUT + MARGIN + 5.0)
    t_null = probe.first_command(lambda u: u == 0.0, t_kill)
    assert t_null - t_kill <= ESTIMATE_TIMEOUT + MARGIN, f"0 V only {t_null - t_kill:.3f} s after the kill"
    assert spin_until(ros, lambda: probe.value("controller", "watchdog") == "tripped", 5.0)
    status, values = probe.latest("controller")
    assert status.level == DiagnosticStatus.ERROR and int(values["watchdog_trips"]) >= 1
    assert "watchdog tripped" in status.message
    # 0 V, repeated, while estimates are missing (at least 50 of them, however slowly this process reads)
    assert spin_until(ros, lambda: len(probe.command_values(t_null)) >= 50, 10.0)
    t_restart = time.monotonic()
    held = probe.command_values(t_null, t_restart)
    assert len(held) >= 50 and set(held) == {0.0}
    graph.start("filter")
    assert spin_until(ros, lambda: probe.first_command(lambda u: u != 0.0, t_restart) is not None, 20.0)
    assert spin_until(ros, lambda: probe.value("controller", "watchdog") == "ok"
                          and int(probe.value("controller", "watchdog_resumes")) >= 1, 5.0)
    values = probe.latest("controller")[1]
    assert int(values["history_resets"]) >= 1                # the law's memory was cleared on resume
    after = probe.command_values(t_restart)
    assert all(math.isfinite(u) and abs(u) <= LIMIT for u in after)
    codes = graph.stop_all()
    _assert_clean_exits(graph, codes)
    _assert_recording_complete(graph, probe)
    assert "final counters" in graph.output("controller")


# -- kill the controller --------------------------------------------------------------------
def test_controller_killed_plant_nulls_the_valve_and_the_joint_holds(ros, graph):
    probe = Probe(ros, ground_truth=True)
    graph.start_all()
    _wait_flowing(ros, graph, probe)
    t_kill = graph.kill("controller")

    def nulled_at():
        return next((t for t, row in probe.truth_rows(t_kill) if row["applied_command"] == 0.0), None)
    assert spin_until(ros, lambda: nulled_at() is not None, COMMAND_TIMEOUT + MARGIN + 5.0)
    t_null = nulled_at()
    assert t_null - t_kill <= COMMAND_TIMEOUT + MARGIN, f"valve at null only {t_null - t_kill:.3f} s after the kill"
    assert spin_until(ros, lambda: probe.value("plant_sim", "watchdog") == "tripped", 5.0)
    status, values = probe.latest("plant_sim")
    assert status.level == DiagnosticStatus.ERROR and int(values["watchdog_trips"]) >= 1
    assert spin_until(ros, lambda: len(probe.truth_rows(t_null)) >= 300, 10.0)       # 0.3 s of samples
    held = probe.truth_rows(t_null)
    assert all(row["applied_command"] == 0.0 for _, row in held)
    angles = [row["angle"] for _, row in held[20:]]
    assert max(angles) - min(angles) < math.radians(0.5), "the joint did not hold with the valve at null"
    t_restart = time.monotonic()
    split = time.time_ns()
    graph.start("controller")
    assert spin_until(ros, lambda: any(row["applied_command"] != 0.0 for _, row in probe.truth_rows(t_restart)),
                          20.0)
    assert spin_until(ros, lambda: probe.value("plant_sim", "watchdog") == "ok"
                          and int(probe.value("plant_sim", "watchdog_resumes")) >= 1, 5.0)
    # A restarted process is discovered by each peer in its own time: wait until the new controller
    # has matched all three readers (plant, recorder, probe), then record a little longer.
    assert spin_until(ros, lambda: int(probe.value("controller", "subscribers", t_restart) or 0) >= 3, 20.0)
    ros.spin_for(0.5)
    codes = graph.stop_all()
    _assert_clean_exits(graph, codes)
    _assert_recording_complete(graph, probe, split)
    # The recording holds the ground truth the probe saw, in order.
    seen = [row for _, row in probe.truth_rows()]
    recorded = [names.decode_labelled(m)
                for m in _read(graph.bag, f"{graph.ns}/{names.GROUND_TRUTH}", Float64MultiArray)]
    key = [(r["stamp_sec"], r["stamp_nanosec"]) for r in seen]
    rkey = [(r["stamp_sec"], r["stamp_nanosec"]) for r in recorded]
    missing = sorted(k for k in set(key) - set(rkey) if rkey[0] <= k <= rkey[-1])
    assert not missing, f"{len(missing)} ground-truth samples the probe saw are not recorded: {missing[:3]}"
    _same_stream(key, rkey)
    by_key = dict(zip(rkey, recorded))
    assert all(by_key[k] == r for k, r in zip(key, seen) if k in by_key)       # field by field


# -- drop and delay a fraction of the measurements -----------------------------------------
class Relay:
    """measured_joint_states -> relayed_joint_states: drops sample k % 10 == 3, delays k % 10 == 7 by one sample."""

    RELAYED = "relayed_joint_states"

    def __init__(self, ros):
        node = ros.probe
        self.pub = node.create_publisher(JointState, self.RELAYED, READER_QOS)
        node.create_subscription(JointState, names.MEASURED_JOINT_STATES, self._on, READER_QOS, raw=True)
        self.forwarding = False
        self.sent: list[int] = []            # stamps (ns) in the order forwarded
        self.dropped = self.delayed = 0
        self._held: bytes | None = None
        self._origin: int | None = None

    @staticmethod
    def stamp_ns(data: bytes) -> int:
        sec, nanosec = struct.unpack_from("<iI", data, 4)      # CDR: 4-byte header, then header.stamp
        return sec * 1_000_000_000 + nanosec

    def _send(self, data: bytes) -> None:
        self.pub.publish(data)
        self.sent.append(self.stamp_ns(data))

    def _on(self, data: bytes) -> None:
        if not self.forwarding:
            return
        stamp = self.stamp_ns(data)
        if self._origin is None:
            self._origin = stamp
        k = round((stamp - self._origin) / 1e6)
        if k % 10 == 3:
            self.dropped += 1
        elif k % 10 == 7:
            self._held = data
            self.delayed += 1
        else:
            self._send(data)
            if self._held is not None:
                self._send(self._held)
                self._held = None

    def expected_filter_counters(self, max_missed: int) -> dict[str, int]:
        """What the filter must count for the stamps forwarded, by the documented rules."""
        seq = StampSequence(1_000_000, max_missed)
        out = {"samples_filled": 0, "rejected.stamp_backwards": 0, "rejected.stamp_repeated": 0,
               "reinit_gap": 0, "reinit_restart": 0}
        for stamp in self.sent:
            verdict, missed = seq.classify(stamp)
            if verdict == "gap":
                out["samples_filled"] += missed
            elif verdict in ("backwards", "repeat"):
                out[f"rejected.stamp_{'backwards' if verdict == 'backwards' else 'repeated'}"] += 1
            elif verdict == "jump":
                out["reinit_gap"] += 1
            elif verdict == "restart":
                out["reinit_restart"] += 1
        return out


def test_dropped_and_delayed_measurements_are_bridged_counted_and_recorded(ros, tmp_path):
    ns = ros.namespace
    relayed = f"{ns}/{Relay.RELAYED}"
    graph = Graph(ros, tmp_path, extra={"filter": [
        "-r", f"{names.MEASURED_JOINT_STATES}:={Relay.RELAYED}",
        "-p", f"qos_overrides.{relayed}.subscription.depth:=1000"]})
    try:
        probe = Probe(ros)
        relay = Relay(ros)
        graph.start_all()
        # Forward only once the filter and the recorder both read the relayed topic.
        assert spin_until(ros, lambda: relay.pub.get_subscription_count() >= 2 or not graph.alive(), 30.0)
        relay.forwarding = True
        _wait_flowing(ros, graph, probe)
        # At least 100 of each fault (about 1 s of readings; longer when this process is starved).
        assert spin_until(ros, lambda: relay.dropped >= 100 and relay.delayed >= 100, 30.0)
        relay.forwarding = False
        ros.spin_for(3 * DIAG_PERIOD + 0.3)          # a report after the last relayed reading
        values = probe.latest("angle_filter")[1]
        expected = relay.expected_filter_counters(5)
        got = {k: int(values[k]) for k in expected}
        assert got == expected
        assert expected["samples_filled"] >= relay.dropped + relay.delayed - 2
        assert expected["rejected.stamp_backwards"] >= relay.delayed - 1
        assert int(values["inputs"]) == len(relay.sent) and int(values["published"]) == len(relay.sent) - sum(
            v for k, v in expected.items() if k.startswith("rejected."))
        # The controller kept commanding, finite and within limits; it saw the same gaps.
        cvalues = probe.latest("controller")[1]
        assert int(cvalues["samples_missed"]) >= 100 and int(cvalues["rejected_total"]) == 0
        assert all(math.isfinite(u) and abs(u) <= LIMIT for u in probe.command_values())
        codes = graph.stop_all()
        _assert_clean_exits(graph, codes)
        _assert_recording_complete(graph, probe)
        recorded = [names.stamp_to_ns(m.header.stamp) for m in _read(graph.bag, relayed, JointState)]
        assert recorded == relay.sent                # everything the relay published, in its order
    finally:
        graph.close()


# -- a hostile publisher ------------------------------------------------------------------------
def _bad_readings(stamp_ns: int) -> list[tuple[str, JointState]]:
    def js(names_, position, velocity=None, effort=None, stamp=stamp_ns):
        msg = JointState(name=names_, position=position)
        if velocity is not None:
            msg.velocity, msg.effort = velocity, effort
        msg.header.stamp = names.ns_to_stamp(stamp)
        return msg
    return [("joint_missing", js(["knee"], [0.1], [0.0], [0.0])),
            ("joint_missing", js([], [])),
            ("arrays_mismatched", js([JOINT], [], [], [])),
            ("arrays_mismatched", js([JOINT, "knee"], [0.1], [0.0], [0.0])),
            ("non_finite", js([JOINT], [math.nan], [math.nan], [math.nan])),
            ("non_finite", js([JOINT], [math.inf], [0.0], [-math.inf])),
            ("stamp_backwards", js([JOINT], [0.2], [0.0], [0.0], stamp=1_000_000_000))]


#: The hostile writer's bytes that no rclpy nor circhyd_ros decodes: truncated headers, a count
#: beyond the data, a Float64 cut short.
GARBAGE = {names.MEASURED_JOINT_STATES: [b"\x00\x01\x00\x00\x05", b"\x00\x01\x00\x00" + b"\xff" * 40],
           names.JOINT_STATES: [b"\x00\x01\x00\x00\x05", b"\x00\x01\x00\x00" + b"\xff" * 40],
           names.VALVE_COMMAND: [b"\x00\x01\x00\x00\x05", b"\x00\x01\x00\x00\x01\x02\x03"]}


def _log_times(output: str, needle: str) -> list[float]:
    """Wall times (s) of the log lines containing ``needle`` (``[LEVEL] [sec.nsec] [node]: ...``)."""
    return [float(line.split("] [", 1)[1].split("]", 1)[0]) for line in output.splitlines() if needle in line]


def test_hostile_publisher_nan_and_malformed_messages_are_rejected_counted_and_recorded(ros, graph):
    probe = Probe(ros, ground_truth=True)
    node = ros.probe
    readings, estimates, commands = names.MEASURED_JOINT_STATES, names.JOINT_STATES, names.VALVE_COMMAND
    hostile = {topic: node.create_publisher(cls, topic, READER_QOS)
               for topic, cls in ((readings, JointState), (estimates, JointState), (commands, Float64))}
    graph.start_all()
    _wait_flowing(ros, graph, probe)
    # Warm-up until every node counts a marked bad message: each has matched the hostile writer.
    warm = JointState(name=["warm_up"], position=[0.0], velocity=[0.0], effort=[0.0])
    targets = (("angle_filter", "rejected.joint_missing", readings, warm),
               ("controller", "rejected.joint_missing", estimates, warm),
               ("plant_sim", "clamped", commands, Float64(data=20.0)))
    warm_sent = {topic: 0 for topic in hostile}

    def matched_recorder(topic: str) -> bool:
        # The recorder, too, must have matched each hostile writer, or it misses the attack.
        readers = node.get_subscriptions_info_by_topic(f"{graph.ns}/{topic}")
        return any(r.node_name == RECORDER_NODE_NAME for r in readers) and \
            hostile[topic].get_subscription_count() >= len(readers)

    def warmed() -> bool:
        done = all(matched_recorder(topic) for topic in hostile)
        for node_name, key, topic, msg in targets:
            if int(probe.value(node_name, key) or 0) < 1:
                hostile[topic].publish(msg)
                warm_sent[topic] += 1
                done = False
        return done
    assert spin_until(ros, warmed, 30.0, every=0.1)
    ros.spin_for(2 * DIAG_PERIOD + 0.2)
    t_base = time.monotonic()
    watched = ("angle_filter", "controller", "plant_sim")
    assert spin_until(ros, lambda: all(probe.latest(n, t_base)[0] is not None for n in watched), 10.0), \
        "no diagnostics report from every node after the warm-up"
    base = {n: probe.latest(n, t_base)[1] for n in watched}
    # The attack: each kind of bad reading and estimate, and bad commands.
    bad_commands = [math.nan, math.inf, -math.inf, 1.0e3, -1.0e6]
    expected: dict[str, int] = {}
    now_ns = names.stamp_to_ns(ros.probe.get_clock().now().to_msg())
    bad = _bad_readings(now_ns)
    for reason, msg in bad:
        expected[reason] = expected.get(reason, 0) + 1
        for topic in (readings, estimates):
            hostile[topic].publish(msg)
            ros.spin_for(0.015)               # real readings in between: never two stale ones in a row
    for u in bad_commands:
        hostile[commands].publish(Float64(data=u))
        ros.spin_for(0.015)
    # Bytes that are no message at all, published raw on the typed topics (what a broken serializer
    # or a corrupted sender would put on the wire).
    for topic, blobs in GARBAGE.items():
        for blob in blobs:
            hostile[topic].publish(blob)
            ros.spin_for(0.015)
    expected["malformed"] = len(GARBAGE[readings])
    reasons = ("malformed", "joint_missing", "arrays_mismatched", "non_finite", "stamp_backwards", "stamp_repeated")

    def counted() -> bool:
        return all(int(probe.value(n, f"rejected.{r}") or -1) - int(base[n][f"rejected.{r}"]) >= expected.get(r, 0)
                   for n in ("angle_filter", "controller") for r in reasons) and \
            int(probe.value("plant_sim", "clamped")) - int(base["plant_sim"]["clamped"]) >= 2 and \
            int(probe.value("plant_sim", "rejected.non_finite")) - int(base["plant_sim"]["rejected.non_finite"]) >= 3 \
            and int(probe.value("plant_sim", "rejected.malformed")) - int(base["plant_sim"]["rejected.malformed"]) \
            >= len(GARBAGE[commands])
    assert spin_until(ros, counted, 10.0)
    ros.spin_for(2 * DIAG_PERIOD + 0.1)           # and not more
    assert graph.alive()
    for node_name in ("angle_filter", "controller"):
        values = probe.latest(node_name)[1]
        for reason in reasons:
            got = int(values[f"rejected.{reason}"]) - int(base[node_name][f"rejected.{reason}"])
            assert got == expected.get(reason, 0), (node_name, reason, values)
        assert int(values["rejected.internal_error"]) == 0
    assert int(probe.value("angle_filter", "reinit_restart")) == 0
    assert int(probe.value("controller", "restarts")) == 0 and int(probe.value("controller", "law_non_finite")) == 0
    plant = probe.latest("plant_sim")[1]
    assert int(plant["rejected.non_finite"]) - int(base["plant_sim"]["rejected.non_finite"]) == 3
    assert int(plant["clamped"]) - int(base["plant_sim"]["clamped"]) == 2
    assert int(plant["rejected.non_finite"]) == 3            # the controller never sent one
    assert int(plant["rejected.malformed"]) == len(GARBAGE[commands])
    # Valve commands: the hostile ones, otherwise only finite ones within the limit; the valve
    # itself only ever got finite commands within the limit.
    seen = [u for u in probe.command_values() if u != 20.0]
    assert sum(1 for u in seen if not math.isfinite(u)) == 3
    assert sorted(u for u in seen if math.isfinite(u) and abs(u) > LIMIT) == [-1.0e6, 1.0e3]
    applied = [row["applied_command"] for _, row in probe.truth_rows()]
    assert applied and all(math.isfinite(u) and abs(u) <= LIMIT for u in applied)
    codes = graph.stop_all()
    _assert_clean_exits(graph, codes)
    _assert_recording_complete(graph, probe)
    # What the hostile publisher sent is in the recording (the warm-up at most as often as sent).
    recorded = [m.data for m in _read(graph.bag, f"{graph.ns}/{commands}", Float64)]
    odd = [u for u in recorded if not math.isfinite(u) or abs(u) > LIMIT]
    assert len([u for u in odd if u != 20.0]) == len(bad_commands)
    assert sorted(u for u in odd if math.isfinite(u) and u != 20.0) == [-1.0e6, 1.0e3]
    assert sum(1 for u in odd if math.isnan(u)) == 1 and sum(1 for u in odd if math.isinf(u)) == 2
    assert sum(1 for u in odd if u == 20.0) <= warm_sent[commands]
    for topic, cls in ((readings, JointState), (estimates, JointState), (commands, Float64)):
        assert _undecodable(graph.bag, f"{graph.ns}/{topic}", cls) == len(GARBAGE[topic]), topic
    for topic in (readings, estimates):
        msgs = _read(graph.bag, f"{graph.ns}/{topic}", JointState)
        odd = [m for m in msgs if list(m.name) != ["warm_up"] and (
            list(m.name) != [JOINT] or len(m.position) != 1 or not math.isfinite(m.position[0])
            or m.header.stamp.sec == 1)]
        assert len(odd) == len(bad), topic
    # Throttled warnings: never two lines about one kind of fault within a second, per node.
    for role in ("filter", "controller", "plant"):
        for needle in ("[rejected.joint_missing:", "[rejected.non_finite:", "[clamped:"):
            times = _log_times(graph.output(role), needle)
            assert all(b - a >= 0.99 for a, b in zip(times, times[1:])), (role, needle, times)
    assert len(_log_times(graph.output("filter"), "[rejected.joint_missing:")) >= 1
