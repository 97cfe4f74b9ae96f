"""``live_view``: the loop's topics served live to Foxglove over its WebSocket protocol (foxglove-sdk).

Each topic of ``topics`` (relative names resolve in the node's namespace) is subscribed, once a
publisher is seen, with rosbag2's QoS rule, and every message is forwarded as it arrived: a
Foxglove channel named by the fully qualified topic, message encoding ``cdr`` and the ``ros2msg``
schema rosbag2 stores, as foxglove_bridge serves ROS 2. So a panel reads the same message paths
live and in a recording: ``config/foxglove_layout.json`` (:mod:`circhyd_ros.cli.write_layout`).

    ros2 run circhyd_ros live_view                # then Foxglove: open ws://localhost:8765
    ros2 run circhyd_ros live_view --ros-args -r __ns:=/left_hip -p port:=8766

Parameters: ``host`` (127.0.0.1: this machine only), ``port`` (8765; 0: any free one), ``topics``.
A port that cannot be bound: one line, status 1; a bad parameter value: one line, status 2.
"""
from __future__ import annotations

import time
from typing import Callable

import foxglove
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from ..bag import qos as qos_yaml
from ..bag.schema import DefinitionNotFoundError, message_class, message_definition
from .recorder_node import GRAPH_TOPICS, request_qos
from .runtime import run_node

NODE_NAME = "live_view"
DEFAULT_PORT = 8765
DEFAULT_HOST = "127.0.0.1"
#: Keep-last depth of the subscriptions (a second of a 1 kHz topic; the server drops, not the reader).
QOS_DEPTH = 1000
DISCOVERY_PERIOD = 0.5
MESSAGE_ENCODING = "cdr"


class LiveView(Node):
    """Subscribes to ``topics`` and logs every message, unchanged, on a Foxglove channel."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        port_range = IntegerRange(from_value=0, to_value=65535, step=1)
        self.declare_parameter("host", DEFAULT_HOST, ParameterDescriptor(
            description="Address the WebSocket server binds to (0.0.0.0: every interface)", read_only=True))
        self.declare_parameter("port", DEFAULT_PORT, ParameterDescriptor(
            description="WebSocket port (0: any free port)", integer_range=[port_range], read_only=True))
        self.declare_parameter("topics", list(GRAPH_TOPICS), ParameterDescriptor(
            description="Topics to serve (relative names resolve in the node's namespace)", read_only=True))
        self.topics = [self.resolve_topic_name(t) for t in self.get_parameter("topics").value]
        self.channels: dict[str, foxglove.Channel] = {}
        self.counts: dict[str, int] = {}
        self._skipped: set[str] = set()
        self._foxglove = foxglove.Context()        # its own: several views in one process stay apart
        host = self.get_parameter("host").value
        try:
            self.server = foxglove.start_server(name=self.get_fully_qualified_name(), host=host,
                                                port=self.get_parameter("port").value, context=self._foxglove)
        except RuntimeError as exc:                # FoxgloveError: the port is taken, the host unknown...
            raise OSError(f"live_view: cannot serve on {host}:{self.get_parameter('port').value}: {exc}") from None
        self.url = f"ws://{'localhost' if host == DEFAULT_HOST else host}:{self.server.port}"
        self._readers = []
        self.discover()
        self._timer = self.create_timer(DISCOVERY_PERIOD, self.discover)
        self.get_logger().info(f"Foxglove live view at {self.url} ({', '.join(self.topics)})")

    @property
    def port(self) -> int:
        """The port the server listens on (the one chosen when ``port`` is 0)."""
        return self.server.port

    def discover(self) -> list[str]:
        """Serve the wanted topics that now have a publisher; the topics newly served."""
        if len(self.channels) + len(self._skipped) == len(self.topics):
            return []
        types = dict(self.get_topic_names_and_types())
        new = []
        for topic in self.topics:
            if topic in self.channels or topic in self._skipped or topic not in types:
                continue
            infos = self.get_publishers_info_by_topic(topic)
            if not infos:
                continue
            try:
                if len(types[topic]) != 1:
                    raise ValueError(f"it has {len(types[topic])} types ({', '.join(types[topic])})")
                type_name = types[topic][0]
                encoding, text = message_definition(type_name)
                msg_type = message_class(type_name)
            except (DefinitionNotFoundError, ImportError, ValueError) as exc:
                self._skipped.add(topic)
                self.get_logger().warning(f"not serving {topic}: {exc}")
                continue
            channel = foxglove.Channel(topic, schema=foxglove.Schema(name=type_name, encoding=encoding,
                                                                      data=text.encode()),
                                       message_encoding=MESSAGE_ENCODING, context=self._foxglove)
            self.channels[topic] = channel
            self.counts[topic] = 0
            offers = [qos_yaml.from_rclpy(i.qos_profile) for i in infos]
            self._readers.append(self.create_subscription(
                msg_type, topic, self._forward(topic, channel), request_qos(offers, QOS_DEPTH),
                raw=True))
            new.append(topic)
        return new

    def _forward(self, topic: str, channel: foxglove.Channel) -> Callable[[bytes], None]:
        counts, log, now = self.counts, channel.log, time.time_ns

        def on_message(data: bytes) -> None:
            log(data, log_time=now())
            counts[topic] += 1
        return on_message

    def destroy_node(self) -> None:
        self.server.stop()
        super().destroy_node()


def main(args=None) -> int:
    """Entry point of ``live_view``: serve until SIGINT/SIGTERM."""
    return run_node(LiveView, args, startup_errors={
        OSError: 1, InvalidParameterValueException: 2, InvalidParameterTypeException: 2})


if __name__ == "__main__":
    raise SystemExit(main())
