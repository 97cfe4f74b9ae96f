"""``replay``: publish a recording (rosbag2's MCAP or this package's) back onto the ROS graph.

``path`` is an MCAP file or a rosbag2 bag directory (its files in ``metadata.yaml`` order, else
its ``*.mcap``).  Each topic is published with the QoS it was recorded with (rosbag2's
``adapt_offer_to_recorded_offers``) unless ``qos_profile_overrides_path`` names a rosbag2
``--qos-profile-overrides-path`` YAML that sets it, on its recorded name (remapping applies),
its CDR bytes as they are, paced by log_time scaled by ``rate``.  By default it first waits (at
most ``wait_timeout`` s) until every replayed topic has a matched reader, then names the topics
that have none and plays anyway; ``wait_for_subscribers:=false`` plays at once, as ``ros2 bag
play`` does.  Other parameters: ``start_offset``, ``loop``, ``topics``, ``delay``,
``allow_partial``.  Unreadable types are skipped with a warning; a damaged file is refused
(exit 1) unless ``allow_partial``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.node import Node
from rclpy.parameter import Parameter

from ..bag import qos as qos_yaml
from ..bag.reader import BagDamagedError, BagReader, BagReadError, ReadReport, bag_files
from ..bag.schema import message_class
from .runtime import parameter_value, run_node

NODE_NAME = "replay"
#: How long, at most, the last messages may take to be acknowledged by reliable readers.
ACK_TIMEOUT_S = 2.0


@dataclass
class ReplayResult:
    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, str] = field(default_factory=dict)
    report: ReadReport | None = None
    loops: int = 0
    #: Topics that had no matched reader when playing started (after the wait, if any).
    unread: list[str] = field(default_factory=list)


def load_qos_overrides(path: str) -> dict[str, dict]:
    """The profiles of a ``--qos-profile-overrides-path`` file; BagReadError naming the file."""
    try:
        return qos_yaml.load_overrides(Path(path).read_text())
    except OSError as exc:
        raise BagReadError(f"qos_profile_overrides_path {path}: {exc.strerror or exc}") from None
    except qos_yaml.QosFormatError as exc:
        raise BagReadError(f"qos_profile_overrides_path {path}: {exc}") from None


class ReplayNode(Node):
    """Publishes a recording (see the module docstring); ``**kwargs`` go to Node.

    Construction opens the files (BagReadError if missing or not MCAP) and creates the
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
        declare("wait_for_subscribers", True)
        declare("wait_timeout", 5.0)
        declare("allow_partial", False)
        declare("qos_profile_overrides_path", "")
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
            raise BagReadError("parameter 'path' (the .mcap file or bag directory to replay) is not set")
        if not self.rate > 0.0:
            raise ValueError(f"rate must be positive (got {self.rate})")
        if self.start_offset < 0.0:
            raise ValueError(f"start_offset must be >= 0 s (got {self.start_offset})")
        if not self.wait_timeout >= 0.0:
            raise ValueError(f"wait_timeout must be >= 0 s (got {self.wait_timeout})")
        overrides_path = get("qos_profile_overrides_path")
        self.qos_overrides = load_qos_overrides(overrides_path) if overrides_path else {}
        self.readers = [BagReader(f) for f in bag_files(self.path)]
        damaged = [r.report for r in self.readers if not r.report.ok]
        if damaged and not self.allow_partial:
            raise BagDamagedError(damaged[0], hint="set allow_partial:=true to replay what is readable")
        self.result = ReplayResult(report=self._report())
        self.publishers_by_topic: dict[str, object] = {}
        log = self.get_logger()
        channels = {}
        for reader in self.readers:
            for ch in sorted(reader.channels.values(), key=lambda c: c.id):
                channels.setdefault(ch.topic, ch)
        for topic, ch in channels.items():
            if self.topics is not None and topic not in self.topics:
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
                self.result.skipped[topic] = why
                log.warning(f"skipping {topic}: {why}")
                continue
            profile = self.qos_overrides.get(topic) or qos_yaml.adapt_offer(ch.offered_qos_profiles)
            self.publishers_by_topic[topic] = self.create_publisher(cls, topic, qos_yaml.to_rclpy(profile))
            self.result.published[topic] = 0
        unused = sorted(set(self.qos_overrides) - set(self.publishers_by_topic))
        if unused:
            log.warning(f"qos_profile_overrides_path: no replayed topic {', '.join(unused)}")
        for report in damaged:
            log.warning(f"the recording is damaged, replaying what is readable: {report.damage()}")
        log.info(f"replaying {self.path}: {len(self.publishers_by_topic)} topics at rate {self.rate:g}"
                 + (f" from {len(self.readers)} files" if len(self.readers) > 1 else "")
                 + (", looping" if self.loop else ""))

    def _report(self) -> ReadReport:
        """The read report of the first damaged file, else of the last file."""
        return next((r.report for r in self.readers if not r.report.ok), self.readers[-1].report)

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

    def unread_topics(self) -> list[str]:
        """The replayed topics that have no matched reader now."""
        return sorted(t for t, p in self.publishers_by_topic.items() if p.get_subscription_count() == 0)

    def wait_for_readers(self, executor=None) -> list[str]:
        """Wait, at most ``wait_timeout`` s, until every replayed topic has a matched reader;
        the topics that still have none (logged).  Playing goes on without them: a topic
        nobody reads (``/rosout`` of a rosbag2 bag, say) must not keep the others from a reader."""
        deadline = time.monotonic() + self.wait_timeout
        while self.unread_topics() and time.monotonic() < deadline:
            if not self._wait(executor, min(deadline, time.monotonic() + 0.01)):
                break
        unread = self.unread_topics()
        if unread:
            self.get_logger().warning(f"no reader after {self.wait_timeout:g} s for {', '.join(unread)}; "
                                      f"playing anyway")
        return unread

    def play(self, executor=None) -> ReplayResult:
        """Publish the recording (again and again with ``loop``) until done or shutdown."""
        if self.wait_for_subscribers:
            self.result.unread = self.wait_for_readers(executor)
        else:
            self.result.unread = self.unread_topics()
        if self.delay > 0.0 and not self._wait(executor, time.monotonic() + self.delay):
            return self.result
        wanted = set(self.publishers_by_topic)
        offset_ns = int(self.start_offset * 1e9)
        while self.context.ok():
            first = None
            wall0 = None
            for reader in self.readers:
                for msg in reader.messages(wanted):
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
                    self.publishers_by_topic[msg.channel.topic].publish(msg.data)
                    self.result.published[msg.channel.topic] += 1
            self.result.loops += 1
            self.result.report = self._report()
            if not self.loop or first is None:
                break
        return self._finish()

    def wait_for_acks(self, timeout_s: float = ACK_TIMEOUT_S) -> bool:
        """Wait, at most ``timeout_s`` in all, until reliable readers acknowledged every message
        (rclpy's ``wait_for_all_acked``): destroying a publisher earlier may lose the last ones."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        acked = True
        for pub in self.publishers_by_topic.values():
            left = max(0.0, deadline - time.monotonic())
            acked &= bool(pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))))
        return acked

    def _finish(self) -> ReplayResult:
        report = self.result.report = self._report()
        if not report.ok:
            self.get_logger().warning(f"replayed what was readable; skipped: {report.damage()}")
        total = sum(self.result.published.values())
        self.get_logger().info(f"replay done: {total} messages published")
        return self.result


def _play(node: "ReplayNode", executor) -> None:
    node.play(executor)
    # Let reliable readers take the last messages before the publishers go away.
    node.wait_for_acks()
    node._wait(executor, time.monotonic() + 0.05)


def main(args=None) -> int:
    """Entry point of ``replay``: exit status 0 when played, 1 when the file cannot be read."""
    return run_node(ReplayNode, args, startup_errors={BagReadError: 1, ValueError: 1}, body=_play)


if __name__ == "__main__":
    raise SystemExit(main())
