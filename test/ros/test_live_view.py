"""live_view serves ROS topics over the Foxglove WebSocket protocol; config/foxglove_layout.json
holds only message paths that exist live and in a run_experiment --engine core recording.

The client is a real WebSocket client (``websockets``) speaking the Foxglove WebSocket protocol:
it reads the server's advertisements, subscribes, and decodes the binary MessageData frames with
the schema the server advertised. foxglove-sdk 0.30.3 names the protocol ``foxglove.sdk.v1``
and answers a handshake that offers only the older ``foxglove.websocket.v1`` with HTTP 400, so
the client offers both, the newer first.
"""
from __future__ import annotations

import json
import math
import os
import re
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap_ros2._dynamic import generate_dynamic
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from websockets.sync.client import connect

from circhyd_ros.bag.reader import BagReader
from circhyd_ros.cli import run_experiment
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME
from circhyd_ros.ros import interfaces as names
from circhyd_ros.cli.write_layout import foxglove_layout
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.live_view import LiveView
from circhyd_ros.ros.plant_node import PlantSimulator

REPO_ROOT = Path(__file__).resolve().parents[2]
LAYOUT_FILE = REPO_ROOT / "config" / "foxglove_layout.json"
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
MESSAGE_DATA = 0x01       # binary opcode of a server MessageData frame


def layout_paths(layout: dict) -> list[tuple[str, str]]:
    """(topic, field path) of every plot series: ``/a/b.data[3]`` -> (``/a/b``, ``data[3]``)."""
    out = []
    for panel in layout["configById"].values():
        for series in panel["paths"]:
            topic, _, path = series["value"].partition(".")
            out.append((topic, path))
    assert out, "the layout has no plot series"
    return out


def evaluate(message, path: str) -> float:
    """A Foxglove message path (``field.sub[i]``) on a decoded message: a number, or AssertionError."""
    value = message
    for part in path.split("."):
        m = re.fullmatch(r"([A-Za-z_]\w*)(?:\[(\d+)\])?", part)
        assert m, f"unsupported path element {part!r}"
        value = getattr(value, m.group(1))
        if m.group(2) is not None:
            assert int(m.group(2)) < len(value), f"{path}: index out of range ({len(value)} elements)"
            value = value[int(m.group(2))]
    assert isinstance(value, (int, float)) and not isinstance(value, bool), f"{path} is {value!r}, not a number"
    return float(value)


def decoder(schema_name: str, schema_text: str):
    return generate_dynamic(schema_name, schema_text)[schema_name]


class FoxgloveClient:
    """foxglove.websocket.v1 client: advertisements, subscriptions, decoded MessageData."""

    def __init__(self, ws):
        assert ws.subprotocol in SUBPROTOCOLS, ws.subprotocol
        self.ws = ws
        self.channels: dict[str, dict] = {}          # topic -> advertised channel
        self.by_subscription: dict[int, dict] = {}
        self.received: dict[str, list] = {}

    def poll(self, timeout: float = 0.05) -> None:
        """Take the frames that arrive within ``timeout`` s of each other."""
        while True:
            try:
                frame = self.ws.recv(timeout=timeout)
            except TimeoutError:
                return
            self._take(frame)

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            op = json.loads(frame)
            if op["op"] == "advertise":
                for ch in op["channels"]:
                    self.channels[ch["topic"]] = ch
        elif frame[0] == MESSAGE_DATA:
            sub_id, _log_time = struct.unpack_from("<IQ", frame, 1)
            ch = self.by_subscription[sub_id]
            self.received[ch["topic"]].append(ch["decode"](bytes(frame[13:])))

    def subscribe(self, topics) -> None:
        subs = []
        for i, topic in enumerate(topics, 1):
            ch = self.channels[topic]
            assert ch["encoding"] == "cdr" and ch["schemaEncoding"] == "ros2msg", ch
            ch["decode"] = decoder(ch["schemaName"], ch["schema"])
            self.by_subscription[i] = ch
            self.received[topic] = []
            subs.append({"id": i, "channelId": ch["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))



def _published(ns: str) -> dict[str, tuple[type, object]]:
    """One message per layout topic, with distinct values, by fully qualified topic."""
    joint = DEFAULT_JOINT_NAME
    state = lambda *x: JointState(name=[joint], position=[x[0]], velocity=[x[1]], effort=[x[2]])  # noqa: E731
    return {
        f"{ns}/{names.REFERENCE}": (JointState, state(0.25, 0.5, 0.75)),
        f"{ns}/{names.JOINT_STATES}": (JointState, state(0.125, -0.5, 2.0)),
        f"{ns}/{names.MEASURED_JOINT_STATES}": (JointState, JointState(name=[joint], position=[0.1171875])),
        f"{ns}/{names.VALVE_COMMAND}": (Float64, Float64(data=-3.5)),
        f"{ns}/{names.CONTROLLER_DIAGNOSTICS}": (Float64MultiArray, names.fill(
            names.labelled_message(names.DIAGNOSTIC_FIELDS), [i + 0.5 for i in range(len(names.DIAGNOSTIC_FIELDS))])),
    }


def test_live_view_serves_every_layout_path_with_the_published_values(ros):
    ns = ros.namespace
    messages = _published(ns)
    pubs = {topic: ros.probe.create_publisher(cls, topic, names.LOOP_QOS) for topic, (cls, _) in messages.items()}
    view = ros.add(LiveView, parameter_overrides=[Parameter("port", value=0)])
    assert view.port > 0 and view.url.endswith(f":{view.port}")
    assert ros.spin_until(lambda: set(messages) <= set(view.channels), 10.0), view.channels
    with connect(f"ws://127.0.0.1:{view.port}", subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
        client = FoxgloveClient(ws)
        deadline = time.monotonic() + 10
        while not set(messages) <= set(client.channels) and time.monotonic() < deadline:
            client.poll()
        assert set(messages) <= set(client.channels), sorted(client.channels)
        client.subscribe(messages)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not all(client.received[t] for t in messages):
            for topic, (_, msg) in messages.items():
                pubs[topic].publish(msg)
            ros.spin_for(0.02)
            client.poll(0.02)
        missing = [t for t in messages if not client.received[t]]
        assert not missing, f"no message decoded on {missing} (forwarded: {view.counts})"
        for topic, path in layout_paths(foxglove_layout(ns)):
            published = evaluate(messages[topic][1], path)
            assert evaluate(client.received[topic][-1], path) == published, (topic, path)
        assert client.received[f"{ns}/{names.JOINT_STATES}"][-1].name == [DEFAULT_JOINT_NAME]


def test_the_running_loop_fills_every_layout_path_live(ros):
    """The three real nodes at 1 kHz: every layout path decodes to a number, and the live
    joint_states are the ROS topic's, stamp for stamp."""
    ns = ros.namespace
    plant = ros.add(PlantSimulator, autostart=False)
    ros.add(AngleFilter)
    ros.add(ControllerNode)
    view = ros.add(LiveView, parameter_overrides=[Parameter("port", value=0)])
    on_ros = {}
    ros.probe.create_subscription(JointState, names.JOINT_STATES, lambda m: on_ros.__setitem__(
        names.stamp_to_ns(m.header.stamp), m.position[0]), names.LOOP_QOS)
    assert ros.spin_until(plant.connected, 10.0)
    plant.start()
    paths = layout_paths(foxglove_layout(ns))
    topics = sorted({topic for topic, _ in paths})
    # reference and controller/diagnostics are published only once someone reads them: live_view does
    assert ros.spin_until(lambda: set(topics) <= set(view.channels), 10.0), sorted(view.channels)
    with connect(f"ws://127.0.0.1:{view.port}", subprotocols=SUBPROTOCOLS, open_timeout=10) as ws:
        client = FoxgloveClient(ws)
        deadline = time.monotonic() + 10
        while not set(topics) <= set(client.channels) and time.monotonic() < deadline:
            client.poll()
        client.subscribe(topics)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and not all(len(client.received[t]) >= 20 for t in topics):
            ros.spin_for(0.02)
            client.poll(0.001)
    counts = {t: len(client.received[t]) for t in topics}
    assert all(n >= 20 for n in counts.values()), counts
    for topic, path in paths:
        value = evaluate(client.received[topic][-1], path)
        assert math.isfinite(value), (topic, path, value)
    live = {names.stamp_to_ns(m.header.stamp): m.position[0] for m in client.received[f"{ns}/{names.JOINT_STATES}"]}
    both = set(live) & set(on_ros)
    assert len(both) >= 10 and all(live[k] == on_ros[k] for k in both), (len(both), len(live), len(on_ros))


def test_layout_file_is_the_generated_layout():
    assert json.loads(LAYOUT_FILE.read_text()) == foxglove_layout(), (
        "config/foxglove_layout.json differs from foxglove_layout(): regenerate it with "
        "circhyd write-layout config/foxglove_layout.json")


def test_every_layout_path_exists_in_a_core_recording(tmp_path):
    assert run_experiment.main(["--engine", "core", "--duration", "0.3", "--output", str(tmp_path),
                                "--compression", "none", "--quiet"]) == 0
    reader = BagReader(tmp_path / "run.mcap")
    paths = layout_paths(json.loads(LAYOUT_FILE.read_text()))
    topics = {topic for topic, _ in paths}
    assert topics <= set(reader.topics()), f"not recorded: {sorted(topics - set(reader.topics()))}"
    first = {}
    for message in reader.messages(sorted(topics)):
        first.setdefault(message.topic, message)
        if len(first) == len(topics):
            break
    for topic, path in paths:
        ch = first[topic].channel
        value = evaluate(decoder(ch.type, ch.schema_text)(first[topic].data), path)
        assert value == value, f"{topic}.{path} is NaN in the recording"


def _live_view(cwd: Path, *parameters: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(REPO_ROOT), PYTHONUNBUFFERED="1")
    args = [a for p in parameters for a in ("-p", p)]
    return subprocess.run([sys.executable, "-m", "circhyd_ros.ros.live_view", "--ros-args", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=60)


def _one_line(result: subprocess.CompletedProcess) -> str:
    lines = [line for line in (result.stdout + result.stderr).splitlines() if line.strip()]
    assert len(lines) == 1 and "Traceback" not in result.stderr, lines
    return lines[0]


def test_live_view_executable_reports_a_taken_port_in_one_line(tmp_path):
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        result = _live_view(tmp_path, f"port:={port}")
    assert result.returncode == 1, result
    assert f"cannot serve on 127.0.0.1:{port}" in _one_line(result)


@pytest.mark.parametrize("value", ["port:=70000", "port:=abc"])
def test_live_view_executable_reports_a_bad_port_in_one_line(tmp_path, value):
    result = _live_view(tmp_path, value)
    assert result.returncode == 2, result
    assert "port" in _one_line(result)
