"""``recorder``: record topics to a rosbag2 bag directory (:mod:`circhyd_ros.bag`).

:class:`Recorder` is the library class (used in-process by the graph runner, or by the node):
it discovers topics and their types from the ROS graph, subscribes with ``raw=True`` (the CDR
bytes, no deserialize/serialize round trip), records the QoS every publisher offered and hands
each message to a :class:`~circhyd_ros.bag.writer.ThreadedBagWriter` (the callback costs a clock
read and a ``deque.append``; chunking, compression and I/O run on the writer thread).
Subscriptions ask what rosbag2 asks (``adapt_request_to_offers``), keep-last ``qos_depth``.

log_time is the receive time on the system clock, or on the node's ROS clock (``clock="ros"``),
or on ``/clock`` (``clock="sim"``: ``ros2 bag record --use-sim-time``, lock-step runs);
publish_time is the middleware's source timestamp, as Jazzy's recorder stores it.
``metadata.yaml`` is written beside the file, so that its directory is a rosbag2 bag directory.
The node :class:`RecorderNode` is the ``recorder`` executable; with ``arm`` it activates the
controller once the recording holds the loop (:class:`ArmWhenRecording`, docs/benchmarks.md).
"""
from __future__ import annotations

import inspect
import re
import time
from datetime import datetime
from pathlib import Path
from typing import Callable, Iterable, Sequence

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from ..bag import qos as qos_yaml
from ..bag.schema import message_class
from ..bag.writer import (DEFAULT_CHUNK_SIZE, DEFAULT_FLUSH_INTERVAL, DEFAULT_QUEUE_SIZE, BagWriteError,
                          RecordingSummary, ThreadedBagWriter)
from ..topics import DIAGNOSTICS, DISARMED_TOPICS, LOOP_TOPICS
from .health import steady_clock
from .runtime import SPIN_SLICE, parameter_value, run_node, spin_for

NODE_NAME = "recorder"
#: Topics a namespaced "all topics" recording still takes (/diagnostics: every node reports there).
GLOBAL_TOPICS = ("/clock", "/parameter_events", DIAGNOSTICS)
DEFAULT_QOS_DEPTH = 1000
CLOCKS = ("system", "ros", "sim")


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
        log_time on ``system`` (wall clock, default), ``ros`` (the node's clock, sim time under
        ``use_sim_time``) or ``sim`` (``use_sim_time`` set on the node: ``/clock``).
    exclude:
        Topic names or regular expressions (full match) not to record.
    """

    def __init__(self, node_or_context: Node | Context, path, topics: Iterable[str] | None = None, *,
                 compression: str = "none", namespace: str | None = None, exclude: Iterable[str] = (),
                 include_hidden: bool = False, qos_depth: int = DEFAULT_QOS_DEPTH, clock: str = "system",
                 flush_interval: float = DEFAULT_FLUSH_INTERVAL,
                 chunk_size: int = DEFAULT_CHUNK_SIZE, queue_size: int = DEFAULT_QUEUE_SIZE,
                 metadata_yaml: bool = True, overwrite: bool = True, custom_data: dict | None = None,
                 discovery_period: float = 0.2, node_name: str = NODE_NAME):
        if clock not in CLOCKS:
            raise ValueError(f"clock must be one of {', '.join(CLOCKS)} (got {clock!r})")
        if not int(qos_depth) > 0:
            raise ValueError(f"qos_depth must be positive (got {qos_depth!r})")
        sim_time = [Parameter("use_sim_time", value=True)] if clock == "sim" else []
        if isinstance(node_or_context, Node):
            self.node, self._own_node = node_or_context, False
            if sim_time:
                self.node.set_parameters(sim_time)
        else:
            self.node = Node(node_name, context=node_or_context, namespace=namespace or None,
                             use_global_arguments=False, start_parameter_services=False,
                             parameter_overrides=sim_time)
            self._own_node = True
        self.namespace = namespace.rstrip("/") if namespace else None
        self.explicit = None if topics is None else [self.node.resolve_topic_name(t) for t in topics]
        self.exclude = [re.compile(e) for e in exclude]
        self.include_hidden = include_hidden
        self.qos_depth = int(qos_depth)
        self.clock = clock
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

    @property
    def metadata_yaml_path(self) -> Path | None:
        """The ``metadata.yaml`` written on close (None: not asked for, or another bag's was there)."""
        return self.writer.writer.metadata_yaml_path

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
            self.node.get_logger().info(f"subscribed to {topic} ({types[0]}, {len(infos)} publisher(s))")
        return new

    def _skip(self, topic: str, why: str) -> None:
        self._skipped.add(topic)
        self.node.get_logger().warning(f"not recording {topic}: {why}")

    def _callback(self, channel: int, counter: list[int]) -> "_TakeWithInfo":
        if self.clock == "system":
            now = time.time_ns
        else:
            ros_clock = self.node.get_clock()

            def now() -> int:
                return ros_clock.now().nanoseconds
        write = self.writer.write

        def on_message(data: bytes, info: dict) -> None:
            received = now()
            seq = info.get("publication_sequence_number")
            if write(channel, data, received, info.get("source_timestamp") or received,
                     counter[0] if seq is None else seq):
                counter[0] += 1
        return _TakeWithInfo(on_message)


class _TakeWithInfo:
    """A subscription callback that takes the message info (source timestamp, sequence number)
    from either executor: rclpy 7.1.6's EventsExecutor calls a two-argument callback with one
    argument, the ``(data, info)`` tuple, where the classic executors pass the two."""

    __signature__ = inspect.Signature([inspect.Parameter(name, inspect.Parameter.POSITIONAL_ONLY)
                                       for name in ("data", "info")])

    def __init__(self, on_message: Callable[[bytes, dict], None]):
        self.on_message = on_message

    def __call__(self, *args) -> None:
        self.on_message(*(args[0] if len(args) == 1 else args))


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
    """The Recorder of ``run_experiment --output DIR``: ``DIR/run.mcap`` and ``DIR/metadata.yaml``,
    the graph's topics (:func:`graph_topics`: the loop's in ``namespace``, ``''`` for none, plus
    ``/diagnostics``, ``/parameter_events`` and, in lock-step, ``/clock``), log_time on ``/clock``
    in lock-step (``clock="sim"``); not started yet.

    Use::

        rec = run_recorder(context, out_dir, namespace=ns, compression="zstd", lockstep=True)
        executor.add_node(rec.node); rec.start()
        spin_until(executor, lambda: ... and rec.connected(graph_topics(ns, lockstep=...)), timeout)
        ... run ...
        rec.drain(executor)          # the last messages in flight
        summary = rec.close()        # RecordingSummary: counts per topic, dropped, bytes
    """
    options.setdefault("clock", "sim" if lockstep else "system")
    return Recorder(node_or_context, Path(output_dir) / RUN_FILE, graph_topics(namespace, lockstep=lockstep),
                    namespace=namespace or None, compression=compression, **options)


# -- the node -------------------------------------------------------------------------------
def bag_file(path: str | Path) -> Path:
    """The ``.mcap`` file of ``path``: itself if it ends in ``.mcap``, else ``path`` is a bag
    directory and the file is ``path/<name>_0.mcap`` (what ``ros2 bag record -o path`` writes)."""
    path = Path(path)
    return path if path.suffix == ".mcap" else path / f"{path.name}_0.mcap"


class ArmWhenRecording:
    """Configure the lifecycle node ``target`` at once and activate it once every topic of
    ``topics`` is subscribed and matched and a message was recorded on each of them that the loop
    publishes while the controller is inactive (:data:`~circhyd_ros.topics.DISARMED_TOPICS`), so
    that the recording holds the control from its first sample (``launch/hip.launch.py
    record:=true``).  Needed because a DDS participant can discover another one a whole
    announcement period (Fast DDS: 3 s) late, see docs/benchmarks.md, "Recorder start".

    The recorder sees its readers matched, not whether the writers matched them (the controller
    publishes ``reference`` only to matched readers).  Endpoint discovery is reliable and in
    order, so a message on a probe reader created after all of them shows that each writer's
    participant has taken in the recorder's readers: one probe per flowing topic, destroyed after
    its first message, then ``activate``."""

    #: Seconds between checks of the gate.
    PERIOD = 0.05
    #: Seconds after which a still-closed gate is reported (once; the wait goes on).
    WARN_AFTER = 10.0

    def __init__(self, node: Node, recorder: Recorder, target: str, topics: Sequence[str]):
        self.node, self.recorder, self.target = node, recorder, target
        self.topics = [node.resolve_topic_name(t) for t in topics]
        disarmed = {node.resolve_topic_name(t) for t in DISARMED_TOPICS}
        self.flowing = [t for t in self.topics if t in disarmed]
        self.client = node.create_client(ChangeState, f"{target}/change_state")
        self.state = "configure"          # -> "wait" -> "activate" -> "done" (or "failed")
        self.probes: dict[str, object] = {}
        self._probed: set[str] = set()
        self._pending = None
        self._since = time.monotonic()
        self._warned = False
        self._timer = node.create_timer(self.PERIOD, self._check, clock=steady_clock())   # not /clock

    def missing(self) -> list[str]:
        """The topics the gate still waits for."""
        subs, counts = self.recorder.subscriptions, self.recorder.counts
        return [t for t in self.topics if t not in subs or subs[t].get_publisher_count() == 0
                or (t in self.flowing and counts.get(t, 0) == 0)]

    def _check(self) -> None:
        if self._pending is not None or self.state in ("done", "failed"):
            return
        if self.state == "configure":
            missing = [] if self.client.service_is_ready() else [self.client.srv_name]
            if not missing:
                self._request("configure")
        else:
            missing = self.missing()
            if not missing and not self.probes:
                self._probe()
            if not missing:
                missing = [t for t in self.flowing if t not in self._probed]
                if not missing:
                    self._destroy_probes()
                    self._request("activate")
        if missing and not self._warned and time.monotonic() - self._since > self.WARN_AFTER:
            self._warned = True
            self.node.get_logger().warning(f"arm: {self.target} not activated after {self.WARN_AFTER:g} s, "
                                           f"still waiting for {', '.join(missing)}")

    def _probe(self) -> None:
        for topic in self.flowing:
            sub = self.recorder.subscriptions[topic]
            self.probes[topic] = self.node.create_subscription(
                message_class(self.recorder.types[topic]), topic, lambda _data, t=topic: self._probed.add(t),
                sub.qos_profile, raw=True)

    def _destroy_probes(self) -> None:
        for sub in self.probes.values():
            self.node.destroy_subscription(sub)
        self.probes.clear()

    def _request(self, transition: str) -> None:
        self._pending = self.client.call_async(ChangeState.Request(transition=Transition(label=transition)))
        self._pending.add_done_callback(lambda future: self._answered(transition, future))

    def _answered(self, transition: str, future) -> None:
        self._pending = None
        result = future.result()
        logger = self.node.get_logger()
        if result is None or not result.success:
            self.state = "failed"
            logger.error(f"arm: {transition} of {self.target} refused (is it already configured, or autostart?)")
        elif transition == "configure":
            self.state = "wait"
            logger.info(f"arm: {self.target} configured (disarmed: 0 V); activating it once the recording holds "
                        f"{', '.join(self.topics)}")
        else:
            self.state = "done"
            self.node.destroy_timer(self._timer)
            logger.info(f"arm: {self.target} activated, every loop topic recording")


class RecorderNode(Node):
    """The ``recorder`` executable's node: parameters -> :class:`Recorder` (started at once).

    ``ros2 run circhyd_ros recorder --ros-args -p path:=run.mcap`` (a file; its directory gets
    ``metadata.yaml``) or ``-p path:=my_bag`` (a bag directory, as ``ros2 bag record -o``; by
    default ``recording_<date>-<time>``).  Parameters: ``path``, ``topics`` (default: every
    topic), ``namespace``, ``exclude``, ``compression`` (none/zstd/lz4), ``flush_interval``,
    ``chunk_size``, ``queue_size``, ``qos_depth``, ``clock`` (system/ros/sim), ``include_hidden``,
    ``overwrite``, ``metadata_yaml`` (default true), ``executor``, ``arm`` (a lifecycle node,
    e.g. ``controller``, to configure at once and activate once the recording holds
    ``arm_topics``, default the loop's: :class:`ArmWhenRecording`).  SIGINT and SIGTERM close
    the file properly (summary, final ``rosbag2`` record, ``metadata.yaml``); an unwritable path
    or a full disk is reported in one line and exits with status 1.
    """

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
        declare("metadata_yaml", True)
        declare("executor", "events")
        declare("arm", "")
        declare("arm_topics", list(LOOP_TOPICS))
        get = self._value
        path = bag_file(get("path") or datetime.now().strftime("recording_%Y_%m_%d-%H_%M_%S"))
        topics = get("topics")
        self.executor_kind = get("executor")
        self.recorder = Recorder(
            self, path, list(topics) if topics else None, compression=get("compression"),
            namespace=get("namespace") or None, exclude=list(get("exclude") or []),
            include_hidden=get("include_hidden"), qos_depth=get("qos_depth"), clock=get("clock"),
            flush_interval=get("flush_interval"), chunk_size=get("chunk_size"), queue_size=get("queue_size"),
            metadata_yaml=get("metadata_yaml"), overwrite=get("overwrite"))
        self.recorder.start()
        what = ", ".join(self.recorder.explicit) if self.recorder.explicit else "all topics"
        self.get_logger().info(f"recording {what} to {self.recorder.path} ({get('compression')})")
        self.arming = ArmWhenRecording(self, self.recorder, get("arm"), list(get("arm_topics"))) if get("arm") else None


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
    if node.recorder.writer.writer.metadata_yaml and node.recorder.metadata_yaml_path is None:
        logger.warning(f"{Path(summary.path).parent / 'metadata.yaml'} is another bag's: left as it was")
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
