"""``replay``: publish a recording (rosbag2's MCAP or this package's) back onto the ROS graph.

Each channel is published with the QoS it was recorded with (rosbag2's
``adapt_offer_to_recorded_offers``: the recorded profile if every recorded publisher agreed,
else rosbag2's default), on its recorded topic name (remapping applies as for any node:
``--ros-args -r /valve_command:=/old/valve_command``), with its type taken from the schema name
and the CDR bytes published as they are.  Messages are paced by log_time, scaled by ``rate``.

Parameters: ``path``, ``rate`` (1.0), ``start_offset`` (s from the first message), ``loop``,
``topics`` (default all), ``delay`` (s before the first message), ``wait_for_subscribers``
(wait, at most ``wait_timeout`` s, until every replayed topic has a subscriber),
``allow_partial`` (False).

A channel whose type is not installed, or that has no schema, is skipped with one warning.  A
truncated file or one with a damaged chunk is refused in one line naming what cannot be read
(exit status 1), unless ``allow_partial``: it is then replayed as far as it is readable, and the
node says what it skipped; a missing file is an error (exit status 1).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

from rclpy.node import Node
from rclpy.parameter import Parameter

from ..bag import qos as qos_yaml
from ..bag.reader import BagDamagedError, BagReader, BagReadError, ReadReport
from ..bag.schema import message_class
from .runtime import parameter_value, run_node

NODE_NAME = "replay"


@dataclass
class ReplayResult:
    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    report: ReadReport | None = None
    loops: int = 0


class ReplayNode(Node):
    """Publishes a recording (see the module docstring); ``**kwargs`` go to Node.

    Construction opens the file (BagReadError if missing or not MCAP) and creates the
    publishers; :meth:`play` publishes, spinning ``executor`` while it waits.
    """

    def _value(self, name: str):
        return parameter_value(self, name)

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        declare = self.declare_parameter
        declare("path", "")
        declare("rate", 1.0)
        declare("start_offset", 0.0)
        declare("loop", False)
        declare("topics", Parameter.Type.STRING_ARRAY)
        declare("delay", 0.0)
        declare("wait_for_subscribers", False)
        declare("wait_timeout", 10.0)
        declare("allow_partial", False)
        get = self._value
        self.path = get("path")
        self.rate = float(get("rate"))
        self.start_offset = float(get("start_offset"))
        self.loop = bool(get("loop"))
        self.delay = float(get("delay"))
        self.wait_for_subscribers = bool(get("wait_for_subscribers"))
        self.wait_timeout = float(get("wait_timeout"))
        self.allow_partial = bool(get("allow_partial"))
        topics = get("topics")
        self.topics = set(topics) if topics else None
        if not self.path:
            raise BagReadError("parameter 'path' (the .mcap file to replay) is not set")
        if not self.rate > 0.0:
            raise ValueError(f"rate must be positive (got {self.rate})")
        if self.start_offset < 0.0:
            raise ValueError(f"start_offset must be >= 0 s (got {self.start_offset})")
        self.reader = BagReader(self.path)
        if not self.reader.report.ok and not self.allow_partial:
            raise BagDamagedError(self.reader.report, hint="set allow_partial:=true to replay what is readable")
        self.result = ReplayResult(report=self.reader.report)
        self.publishers_by_channel: dict[int, object] = {}
        log = self.get_logger()
        for ch in sorted(self.reader.channels.values(), key=lambda c: c.id):
            if self.topics is not None and ch.topic not in self.topics:
                continue
            why = None
            if ch.schema_id == 0 or not ch.type:
                why = "the channel has no schema (message type unknown)"
            elif ch.message_encoding != "cdr":
                why = f"message encoding {ch.message_encoding!r} is not cdr"
            else:
                try:
                    cls = message_class(ch.type)
                except (ImportError, ValueError) as exc:
                    why = f"message type {ch.type} is not installed ({exc})"
            if why is not None:
                self.result.skipped[ch.topic] = why
                log.warning(f"skipping {ch.topic}: {why}")
                continue
            qos = qos_yaml.to_rclpy(qos_yaml.adapt_offer(ch.offered_qos_profiles))
            self.publishers_by_channel[ch.id] = self.create_publisher(cls, ch.topic, qos)
            self.result.published[ch.topic] = 0
        if not self.reader.report.ok:
            log.warning(f"the recording is damaged, replaying what is readable: {self.reader.report.damage()}")
        log.info(f"replaying {self.path}: {len(self.publishers_by_channel)} topics at rate {self.rate:g}"
                 + (", looping" if self.loop else ""))

    def _wait(self, executor, until: float) -> bool:
        """Spin until the monotonic time ``until``; False if the context shut down."""
        ctx = self.context
        while True:
            remaining = until - time.monotonic()
            if not ctx.ok():
                return False
            if remaining <= 0.0:
                return True
            if remaining > 0.002 and executor is not None:
                executor.spin_once(timeout_sec=remaining - 0.001)
            else:
                time.sleep(min(remaining, 0.0005))

    def play(self, executor=None) -> ReplayResult:
        """Publish the recording (again and again with ``loop``) until done or shutdown."""
        if self.wait_for_subscribers:
            deadline = time.monotonic() + self.wait_timeout
            while any(p.get_subscription_count() == 0 for p in self.publishers_by_channel.values()):
                if time.monotonic() > deadline or not self._wait(executor, time.monotonic() + 0.01):
                    break
        if self.delay > 0.0 and not self._wait(executor, time.monotonic() + self.delay):
            return self.result
        wanted = {self.reader.channels[c].topic for c in self.publishers_by_channel}
        offset_ns = int(self.start_offset * 1e9)
        while self.context.ok():
            first = None
            wall0 = None
            for msg in self.reader.messages(wanted):
                if first is None:
                    first = msg.log_time
                if msg.log_time < first + offset_ns:
                    continue
                if wall0 is None:
                    wall0 = time.monotonic()
                    start = first + offset_ns
                target = wall0 + (msg.log_time - start) / 1e9 / self.rate
                if target > time.monotonic() and not self._wait(executor, target):
                    return self._finish()
                self.publishers_by_channel[msg.channel.id].publish(msg.data)
                self.result.published[msg.channel.topic] += 1
            self.result.loops += 1
            self.result.report = self.reader.report
            if not self.loop or first is None:
                break
        return self._finish()

    def _finish(self) -> ReplayResult:
        report = self.result.report = self.reader.report
        if not report.ok:
            self.get_logger().warning(f"replayed what was readable; skipped: {report.damage()}")
        total = sum(self.result.published.values())
        self.get_logger().info(f"replay done: {total} messages published")
        return self.result


def _play(node: "ReplayNode", executor) -> None:
    node.play(executor)
    # Let reliable readers take the last messages before the publishers go away.
    node._wait(executor, time.monotonic() + 0.2)


def main(args=None) -> int:
    """Entry point of ``replay``: exit status 0 when played, 1 when the file cannot be read."""
    return run_node(ReplayNode, args, startup_errors={BagReadError: 1, ValueError: 1}, body=_play)


if __name__ == "__main__":
    raise SystemExit(main())
