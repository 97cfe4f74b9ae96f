"""``recorder``: record topics to a rosbag2-compatible MCAP file (:mod:`circhyd_ros.bag`).

:class:`Recorder` is the library class (used in-process by the graph runner, or by the node):
it discovers topics and their types from the ROS graph, subscribes with ``raw=True`` (the CDR
bytes as they arrive, no deserialize/serialize round trip), records the QoS every publisher
offered (``get_publishers_info_by_topic``) and hands each message to a
:class:`~circhyd_ros.bag.writer.ThreadedBagWriter`: the subscription callback costs one clock
read and one ``deque.append``; chunking, compression and file I/O run on the writer thread.

Subscriptions ask for what rosbag2 asks for (``adapt_request_to_offers``): reliable if every
publisher offers reliable, transient-local if every publisher offers it, and keep-last
``qos_depth`` (default 1000, about a second of the 1 kHz topics, so that a busy executor does not
overwrite samples in the reader's history).

log_time is the receive time (system clock by default, the node's ROS clock with
``clock="ros"``); publish_time is the publisher's source time when the executor passes message
info (``message_info=True``; the EventsExecutor cannot, so by default it equals log_time).

The node ``recorder`` (``ros2 run circhyd_ros recorder --ros-args -p path:=run.mcap``) has the
parameters ``path``, ``topics`` (default: every topic), ``namespace``, ``exclude``,
``compression`` (none/zstd/lz4), ``flush_interval``, ``chunk_size``, ``queue_size``,
``qos_depth``, ``clock``, ``include_hidden``, ``overwrite``, ``metadata_yaml`` and ``executor``.
SIGINT and SIGTERM close the file properly (summary, final ``rosbag2`` record); an unwritable
path or a full disk is reported in one line and exits with status 1.
"""
from __future__ import annotations

import re
import time
from datetime import datetime
from typing import Iterable, Sequence

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag import qos as qos_yaml
from ..bag.schema import message_class
from ..bag.writer import (DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, DEFAULT_QUEUE_SIZE, BagWriteError,
                          RecordingSummary, ThreadedBagWriter)
from ..topics import DIAGNOSTICS, LOOP_TOPICS
from .runtime import SPIN_SLICE, parameter_value, run_node, spin_for

NODE_NAME = "recorder"
#: Topics a namespaced "all topics" recording still takes (/diagnostics: every node reports there).
GLOBAL_TOPICS = ("/clock", "/parameter_events", DIAGNOSTICS)
DEFAULT_QOS_DEPTH = 1000


def _hidden(topic: str) -> bool:
    return any(part.startswith("_") for part in topic.split("/") if part)


def request_qos(offers: Sequence[dict], depth: int) -> QoSProfile:
    """rosbag2's ``adapt_request_to_offers`` with keep-last ``depth``."""
    reliable = bool(offers) and all(o["reliability"] == "reliable" for o in offers)
    transient = bool(offers) and all(o["durability"] == "transient_local" for o in offers)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable or not offers else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE)


class Recorder:
    """Record ROS topics into a rosbag2-compatible MCAP file.

    Parameters
    ----------
    node_or_context:
        A Node to create the subscriptions on (they run wherever that node is spun), or an
        initialized Context, for which a node ``node_name`` is made (spin :attr:`node`).
    path:
        The ``.mcap`` file (its directory is created).
    topics:
        Topic names to record (relative names resolve against the node's namespace); None:
        every topic discovered, within ``namespace`` if given, plus ``/clock``,
        ``/parameter_events`` and ``/diagnostics`` (and ``/rosout`` when no namespace is given), re-discovered every
        ``discovery_period`` seconds as ``ros2 bag record -a`` does.
    compression:
        ``none``, ``zstd`` or ``lz4`` (per chunk).
    flush_interval, chunk_size, queue_size, metadata_yaml, overwrite, custom_data:
        See :class:`~circhyd_ros.bag.writer.ThreadedBagWriter` / ``McapBagWriter``.
    qos_depth:
        Keep-last depth of the subscriptions.
    clock:
        ``system`` (wall clock, default) or ``ros`` (the node's clock, sim time under
        ``use_sim_time``) for log_time.
    message_info:
        Take the publisher's source timestamp as publish_time (not with the EventsExecutor).
    exclude:
        Topic names or regular expressions (full match) not to record.
    """

    def __init__(self, node_or_context: Node | Context, path, topics: Iterable[str] | None = None, *,
                 compression: str = "none", namespace: str | None = None, exclude: Iterable[str] = (),
                 include_hidden: bool = False, qos_depth: int = DEFAULT_QOS_DEPTH, clock: str = "system",
                 message_info: bool = False, flush_interval: float = DEFAULT_FLUSH_INTERVAL,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, queue_size: int = DEFAULT_QUEUE_SIZE,
                 metadata_yaml: bool = False, overwrite: bool = True, custom_data: dict | None = None,
                 discovery_period: float = 0.2, node_name: str = NODE_NAME):
        if clock not in ("system", "ros"):
            raise ValueError(f"clock must be 'system' or 'ros' (got {clock!r})")
        if not int(qos_depth) > 0:
            raise ValueError(f"qos_depth must be positive (got {qos_depth!r})")
        if isinstance(node_or_context, Node):
            self.node, self._own_node = node_or_context, False
        else:
            self.node = Node(node_name, context=node_or_context, namespace=namespace or None,
                             use_global_arguments=False, start_parameter_services=False)
            self._own_node = True
        self.namespace = namespace.rstrip("/") if namespace else None
        self.explicit = None if topics is None else [self.node.resolve_topic_name(t) for t in topics]
        self.exclude = [re.compile(e) for e in exclude]
        self.include_hidden = include_hidden
        self.qos_depth = int(qos_depth)
        self.clock = clock
        self.message_info = message_info
        self.discovery_period = discovery_period
        self.writer = ThreadedBagWriter(path, compression=compression, flush_interval=flush_interval,
                                        chunk_size=chunk_size, queue_size=queue_size, metadata_yaml=metadata_yaml,
                                        overwrite=overwrite, custom_data=custom_data)
        self.path = self.writer.path
        self.subscriptions: dict[str, object] = {}
        self.types: dict[str, str] = {}
        self._counts: dict[str, list[int]] = {}
        self._skipped: set[str] = set()
        self._timer = None
        self._started = False
        self._closed = False
        self._summary: RecordingSummary | None = None

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> "Recorder":
        """Open the file (BagWriteError if it cannot be written), subscribe to what is there."""
        if self._started:
            return self
        self.writer.open()
        self._started = True
        self.discover()
        self._timer = self.node.create_timer(self.discovery_period, self._on_discovery_timer)
        return self

    def _on_discovery_timer(self) -> None:
        if self.writer.error is not None:
            return
        if self.explicit is not None and len(self.subscriptions) == len(self.explicit):
            return
        self.discover()

    def stop(self) -> None:
        """Stop taking messages (subscriptions and the discovery timer destroyed)."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        for sub in self.subscriptions.values():
            try:
                self.node.destroy_subscription(sub)
            except Exception:  # pragma: no cover - context already shut down
                pass
        self.subscriptions.clear()

    def close(self) -> RecordingSummary:
        """Stop, drain the queue, write the summary and close the file; the summary (idempotent).

        Raises BagWriteError if the file could not be written completely.
        """
        if self._closed:
            return self._summary
        self._closed = True
        self.stop()
        try:
            if self._started:
                self._summary = self.writer.close()
            else:
                self._summary = RecordingSummary(str(self.path), 0, {}, complete=False, error="never started")
        finally:
            if self._own_node:
                self.node.destroy_node()
        return self._summary

    def drain(self, executor, quiet: float = 0.2, timeout: float = 5.0) -> bool:
        """Spin ``executor`` until no message arrived for ``quiet`` s (at most ``timeout`` s)."""
        deadline = time.monotonic() + timeout
        last, since = sum(self.counts.values()), time.monotonic()
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
            total = sum(self.counts.values())
            if total != last:
                last, since = total, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return True
        return False

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.close()

    # -- state --------------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages taken per topic so far."""
        return {topic: c[0] for topic, c in self._counts.items()}

    @property
    def dropped(self) -> int:
        return self.writer.dropped

    @property
    def error(self) -> BagWriteError | None:
        return self.writer.error

    def connected(self, topics: Iterable[str] | None = None) -> bool:
        """Every topic in ``topics`` (default: the explicit list, else those subscribed) is
        subscribed and matched with at least one publisher."""
        wanted = self.explicit if topics is None else [self.node.resolve_topic_name(t) for t in topics]
        if wanted is None:
            wanted = list(self.subscriptions)
        return bool(wanted) and all(t in self.subscriptions and self.subscriptions[t].get_publisher_count() > 0
                                    for t in wanted)

    # -- discovery ----------------------------------------------------------------------------
    def _wanted(self, topic: str) -> bool:
        if any(e.fullmatch(topic) for e in self.exclude):
            return False
        if self.explicit is not None:
            return topic in self.explicit
        if not self.include_hidden and _hidden(topic):
            return False
        if topic in GLOBAL_TOPICS:
            return True
        if self.namespace is None:
            return True
        return topic == self.namespace or topic.startswith(self.namespace + "/")

    def discover(self) -> list[str]:
        """Subscribe to wanted topics that appeared in the graph; the topics newly subscribed."""
        if not self._started or self._closed:
            return []
        new = []
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscriptions or topic in self._skipped or not self._wanted(topic):
                continue
            if len(types) != 1:
                self._skip(topic, f"it has {len(types)} types ({', '.join(types)})")
                continue
            try:
                cls = message_class(types[0])
            except (ImportError, ValueError) as exc:
                self._skip(topic, f"its type {types[0]} is not installed ({exc})")
                continue
            infos = self.node.get_publishers_info_by_topic(topic)
            if not infos:
                continue                       # only subscribers so far: nothing to record yet
            offers = [qos_yaml.from_rclpy(i.qos_profile) for i in infos]
            channel = self.writer.add_topic(topic, types[0], offers)
            counter = [0]
            self._counts[topic] = counter
            self.types[topic] = types[0]
            self.subscriptions[topic] = self.node.create_subscription(
                cls, topic, self._callback(channel, counter), request_qos(offers, self.qos_depth), raw=True)
            new.append(topic)
        return new

    def _skip(self, topic: str, why: str) -> None:
        self._skipped.add(topic)
        self.node.get_logger().warning(f"not recording {topic}: {why}")

    def _callback(self, channel: int, counter: list[int]):
        write = self.writer.write
        if self.clock == "ros":
            ros_clock = self.node.get_clock()

            def now() -> int:
                return ros_clock.now().nanoseconds
        else:
            now = time.time_ns
        if self.message_info:
            def on_message_with_info(data: bytes, info) -> None:
                received = now()
                source = info.get("source_timestamp") if isinstance(info, dict) else None
                seq = info.get("publication_sequence_number") if isinstance(info, dict) else None
                if write(channel, data, received, source or received, seq or counter[0]):
                    counter[0] += 1
            return on_message_with_info

        def on_message(data: bytes) -> None:
            if write(channel, data, now(), None, counter[0]):
                counter[0] += 1
        return on_message


# -- for run_experiment ----------------------------------------------------------------------
RUN_FILE = "run.mcap"
#: The graph's topics a run recording must hold (relative ones in its namespace; /diagnostics is absolute).
GRAPH_TOPICS = LOOP_TOPICS + (DIAGNOSTICS,)


def graph_topics(namespace: str, *, lockstep: bool) -> list[str]:
    """Fully qualified topics of the graph in ``namespace`` (with /clock in lock-step)."""
    ns = namespace.rstrip("/")
    return ([t if t.startswith("/") else f"{ns}/{t}" for t in GRAPH_TOPICS] + (["/clock"] if lockstep else [])
            + ["/parameter_events"])


def run_recorder(node_or_context, output_dir, *, namespace: str, compression: str = "none",
                 lockstep: bool = True, **options) -> Recorder:
    """The Recorder of ``run_experiment --output DIR``: ``DIR/run.mcap``, the graph's topics
    (:func:`graph_topics`: the loop's in ``namespace``, ``''`` for none, plus ``/diagnostics``,
    ``/parameter_events`` and, in lock-step, ``/clock``); not started yet.

    Use::

        rec = run_recorder(context, out_dir, namespace=ns, compression="zstd", lockstep=True)
        executor.add_node(rec.node); rec.start()
        spin_until(executor, lambda: ... and rec.connected(graph_topics(ns, lockstep=...)), timeout)
        ... run ...
        rec.drain(executor)          # the last messages in flight
        summary = rec.close()        # RecordingSummary: counts per topic, dropped, bytes
    """
    from pathlib import Path
    return Recorder(node_or_context, Path(output_dir) / RUN_FILE, graph_topics(namespace, lockstep=lockstep),
                    namespace=namespace or None, compression=compression, **options)


# -- the node -------------------------------------------------------------------------------
class RecorderNode(Node):
    """The ``recorder`` executable's node: parameters -> :class:`Recorder` (started at once)."""

    def _value(self, name: str):
        return parameter_value(self, name)

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        string_array = Parameter.Type.STRING_ARRAY
        declare = self.declare_parameter
        declare("path", "")
        declare("topics", string_array)
        declare("namespace", "")
        declare("exclude", string_array)
        declare("compression", "none")
        declare("flush_interval", DEFAULT_FLUSH_INTERVAL)
        declare("chunk_size", DEFAULT_CHUNK_SIZE)
        declare("queue_size", DEFAULT_QUEUE_SIZE)
        declare("qos_depth", DEFAULT_QOS_DEPTH)
        declare("clock", "system")
        declare("include_hidden", False)
        declare("overwrite", False)
        declare("metadata_yaml", False)
        declare("executor", "events")
        get = self._value
        path = get("path") or datetime.now().strftime("recording_%Y_%m_%d-%H_%M_%S.mcap")
        topics = get("topics")
        self.executor_kind = get("executor")
        self.recorder = Recorder(
            self, path, list(topics) if topics else None, compression=get("compression"),
            namespace=get("namespace") or None, exclude=list(get("exclude") or []),
            include_hidden=get("include_hidden"), qos_depth=get("qos_depth"), clock=get("clock"),
            message_info=self.executor_kind != "events", flush_interval=get("flush_interval"),
            chunk_size=get("chunk_size"), queue_size=get("queue_size"), metadata_yaml=get("metadata_yaml"),
            overwrite=get("overwrite"))
        self.recorder.start()
        what = ", ".join(self.recorder.explicit) if self.recorder.explicit else "all topics"
        self.get_logger().info(f"recording {what} to {self.recorder.path} ({get('compression')})")


def _record(node: RecorderNode, executor) -> None:
    """Spin until shutdown or a write error."""
    ctx = node.context
    while ctx.ok() and node.recorder.error is None:
        spin_for(executor, SPIN_SLICE)


def _close(node: RecorderNode) -> int:
    """Close the file, however the run ended; 1 if that failed."""
    logger = node.get_logger()
    try:
        summary = node.recorder.close()
    except BagWriteError as exc:
        logger.fatal(str(exc))
        return 1
    total = sum(summary.counts.values())
    logger.info(f"closed {summary.path}: {total} messages on {len(summary.counts)} topics"
                + (f", {summary.dropped} dropped (queue full)" if summary.dropped else ""))
    return 0


def main(args=None) -> int:
    """Entry point of ``recorder``: spin until SIGINT/SIGTERM, then close the file."""
    return run_node(RecorderNode, args, startup_errors={BagWriteError: 1, ValueError: 1},
                    body=_record, finish=_close)


if __name__ == "__main__":
    raise SystemExit(main())
