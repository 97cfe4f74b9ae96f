"""The three nodes in one process, one executor, no launch: the ROS engine of ``run_experiment``.

:func:`run_graph` builds plant_sim, angle_filter and controller from parameter
files, as ``ros2 run ... --params-file`` does (``run_experiment``), or from an
:class:`~circhyd_ros.core.closed_loop.ExperimentConfig` as parameter overrides (the Python API),
a recorder node that subscribes to their topics, arms the controller (``configure``,
``activate`` through its lifecycle services), waits until every topic is connected, starts the
plant, spins until every sample is recorded and disarms the controller (``deactivate``).  In
lock-step (default) the run reproduces :func:`~circhyd_ros.core.closed_loop.simulate` sample for
sample; with ``realtime=True`` the plant ticks on the wall clock.
"""
from __future__ import annotations

import gc
import math
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from ..core.closed_loop import SERIES, ExperimentConfig, SimulationResult, experiment_metrics
from ..core.control.registry import LAWS
from ..core.params import ParameterError, ParameterGroup, ValveLimitParameters
from ..topics import normalize_namespace
from . import cdr
from . import interfaces as names
from .controller_node import ControllerNode
from .filter_node import AngleFilter
from .lifecycle import LifecycleClient
from .node_params import (DEFAULT_JOINT_NAME, NODES, ControllerNodeParameters, PlantNodeParameters,
                          load_node_groups)
from .parameters import parameter_overrides
from .plant_node import PlantSimulator
from .runtime import freeze_startup_objects, make_executor, spin_for, spin_until

#: Wall seconds without a new sample after which a run is declared stalled.
STALL_TIMEOUT = 10.0
#: Wall seconds to wait for discovery.
CONNECT_TIMEOUT = 10.0
#: Real time: wall seconds to wait for the last messages after the plant's last sample.
DRAIN_TIME = 0.5
#: Lock-step with a recording: messages queued for the file above which the graph pauses (the
#: writer thread then has the GIL to itself), and the longest pause at a time (well below the
#: plant's lockstep_timeout, so that a pause never counts as a missing command).
RECORD_BACKLOG = 20_000
RECORD_PAUSE = 0.2
#: Wall seconds of one spin slice of the run loop (progress, stall and backlog checks between them).
SLICE = 0.05

#: Series filled from plant/ground_truth and from controller/diagnostics (same element names);
#: both layouts start with stamp_sec, stamp_nanosec.
_TRUTH = names.GROUND_TRUTH_FIELDS[2:]
_DIAG = names.DIAGNOSTIC_FIELDS[2:]


def node_overrides(config: ExperimentConfig, *, lockstep: bool,
                   params_files: Sequence[str | Path] | None = None) -> dict[str, list[Parameter]]:
    """``parameter_overrides`` of plant_sim, angle_filter and controller.

    With ``params_files`` (which the nodes read themselves, as ``ros2 run ... --params-file``
    does): only what the experiment decides on top of them, as ``-p`` would, which are the
    plant's ``lockstep``, the controller's ``law``, ``plant.payload_mass_kg`` and
    ``sensor.seed``. Without: every group of ``config``, node-only parameters at their defaults
    (the Python API). Under lock-step the filter and the controller use sim time. The controller
    never autostarts: :func:`run_graph` configures and activates it through its lifecycle services.
    """
    if params_files is not None:
        out = {"plant_sim": [Parameter("lockstep", value=lockstep),
                             Parameter("plant.payload_mass_kg", value=config.plant.payload_mass_kg),
                             Parameter("sensor.seed", value=config.sensor.seed)],
               "angle_filter": [], "controller": [Parameter("law", value=config.law)]}
    else:
        groups: dict[str, dict[str, ParameterGroup]] = {
            "plant_sim": {"timing": config.timing, "plant": config.plant, "sensor": config.sensor,
                          "": PlantNodeParameters(lockstep=lockstep)},
            "angle_filter": {"timing": config.timing, "filter": config.filter},
            "controller": {"timing": config.timing, "reference": config.reference,
                           "plant": ValveLimitParameters(config.plant.valve_limit),
                           "": ControllerNodeParameters(law=config.law),
                           **{law: config.controllers.get(law) or cls.parameter_class()
                              for law, cls in LAWS.items()}},
        }
        out = {node: parameter_overrides(g) for node, g in groups.items()}
    if lockstep:
        for node in ("angle_filter", "controller"):
            out[node].append(Parameter("use_sim_time", value=True))
    out["controller"].append(Parameter("autostart", value=False))     # armed by run_graph, once all is built
    return out


def graph_joint_name(params_files: Sequence[str | Path]) -> str:
    """The joint the three nodes share in ``params_files``; ParameterError if their joint_name differ."""
    joints = {node: load_node_groups(list(params_files), node)[""].joint_name for node in NODES}
    if len(set(joints.values())) != 1:
        raise ParameterError(f"joint_name must be the same for the three nodes (got {joints})")
    return joints["controller"]


class GraphRecorder(Node):
    """Files the graph's messages under their sample index: the series of ``simulate``.

    Ground truth and the A/D reading come from ``plant/ground_truth``, x1, x2, x3 from
    ``joint_states``, the command, the control terms and the reference from
    ``controller/diagnostics``.
    """

    TOPICS = ("truth", "estimate", "diagnostics")

    def __init__(self, samples: int, sample_period: float, joint: str = DEFAULT_JOINT_NAME, **kwargs):
        super().__init__("graph_recorder", **kwargs)
        self.samples = samples
        self._period_ns = names.period_ns(sample_period)
        self.origin_ns = 0
        self.series = {name: np.full(samples, math.nan) for name in SERIES}
        self.series["time"] = np.arange(samples) * sample_period
        self.received = dict.fromkeys(self.TOPICS, 0)
        self.present = {topic: np.zeros(samples, dtype=bool) for topic in self.TOPICS}   # filed, per sample
        self.remaining = samples * len(self.TOPICS)
        self.done = Future()             # every sample of every topic filed
        qos = names.LOOP_QOS
        self._truth_codec = cdr.LabelledArrayCodec(names.GROUND_TRUTH_FIELDS)
        self._diag_codec = cdr.LabelledArrayCodec(names.DIAGNOSTIC_FIELDS)
        self._estimate_codec = cdr.JointStateCodec([joint], cdr.ARRAYS)
        self._subs = [      # serialized, decoded by circhyd_ros.ros.cdr (see there why)
            self.create_subscription(Float64MultiArray, names.GROUND_TRUTH, self._on_truth, qos, raw=True),
            self.create_subscription(JointState, names.JOINT_STATES, self._on_estimate, qos, raw=True),
            self.create_subscription(Float64MultiArray, names.CONTROLLER_DIAGNOSTICS, self._on_diagnostics, qos,
                                     raw=True),
        ]

    def connected(self) -> bool:
        return all(sub.get_publisher_count() > 0 for sub in self._subs)

    @property
    def recorded(self) -> int:
        """Samples for which every topic has been seen (a lower bound)."""
        return min(self.received.values())

    def _index(self, sec: float, nanosec: float) -> int | None:
        k = round((int(sec) * 1_000_000_000 + int(nanosec) - self.origin_ns) / self._period_ns)
        return k if 0 <= k < self.samples else None

    def _file(self, topic: str, data: bytes, codec: cdr.LabelledArrayCodec, keys: tuple[str, ...]) -> None:
        try:
            values = codec.unpack(data)
        except cdr.MalformedMessage:
            return                                  # not our nodes' layout (the run then stalls)
        k = self._index(values[0], values[1])          # stamp_sec, stamp_nanosec come first
        if k is not None:
            series = self.series
            for i, key in enumerate(keys, 2):
                series[key][k] = values[i]
            self._filed(topic, k)

    def _on_truth(self, data: bytes) -> None:
        self._file("truth", data, self._truth_codec, _TRUTH)

    def _on_diagnostics(self, data: bytes) -> None:
        self._file("diagnostics", data, self._diag_codec, _DIAG)

    def _on_estimate(self, data: bytes) -> None:
        try:
            msg = self._estimate_codec.unpack(data)
            x = (msg.position[0], msg.velocity[0], msg.effort[0])
        except (cdr.MalformedMessage, IndexError):
            return
        k = self._index(msg.sec, msg.nanosec)
        if k is not None:
            self.series["x1"][k], self.series["x2"][k], self.series["x3"][k] = x
            self._filed("estimate", k)

    def _filed(self, topic: str, k: int) -> None:
        """Sample ``k`` of ``topic`` is in the series; counted once (a lock-step start may re-send
        sample 0, and the filter then answers it again)."""
        present = self.present[topic]
        if present[k]:
            return
        present[k] = True
        self.received[topic] += 1
        self.remaining -= 1
        if self.remaining <= 0 and not self.done.done():
            self.done.set_result(True)


def _spin_until_recorded(ex, context: Context, plant: PlantSimulator, recorder: GraphRecorder, realtime: bool,
                         progress: Callable[[float], None] | None, sample_period: float,
                         backlog: Callable[[], int] | None = None) -> None:
    """Spin until every sample is recorded (real time: or the plant stopped and the rest drained).

    ``backlog``: messages the recording has yet to write. In lock-step the graph can outrun the
    file (it is simulated time); above :data:`RECORD_BACKLOG` it pauses up to
    :data:`RECORD_PAUSE` at a time until the writer caught up, so that nothing is dropped. In
    real time it never waits: a recording that cannot keep up drops and counts."""
    n = recorder.samples
    every = max(1, int(round(1.0 / sample_period)))
    reported = 0
    last, last_change = -1, time.monotonic()
    drain_until = None
    clock = time.monotonic
    slice_sec = SLICE
    while not spin_for(ex, slice_sec, recorder.done):
        now = clock()
        if not context.ok():
            raise KeyboardInterrupt("ROS context shut down during the run")
        if backlog is not None and not realtime:
            queued = backlog()
            if queued > RECORD_BACKLOG:       # pause, then spin in short slices until it caught up
                pause_until = now + RECORD_PAUSE
                while backlog() > RECORD_BACKLOG // 4 and clock() < pause_until:
                    time.sleep(0.005)
                slice_sec = SLICE / 10.0
                now = last_change = clock()   # a pause is no stall
            elif queued < RECORD_BACKLOG // 4:
                slice_sec = SLICE
        done = recorder.recorded
        if done != last:
            last, last_change = done, now
        if progress is not None and done // every > reported:
            reported = done // every
            progress(min(done / n, 1.0))
        if realtime and plant.finished:
            drain_until = drain_until or now + DRAIN_TIME
            if now > drain_until:
                return
        elif now - last_change > STALL_TIMEOUT:
            raise RuntimeError(f"ROS graph stalled at sample {done} of {n} (no progress for {STALL_TIMEOUT:g} s)")
    if progress is not None:
        progress(1.0)


def recording_summary(summary) -> dict:
    """A RecordingSummary as plain JSON-ready values."""
    return {"path": str(summary.path), "messages": summary.message_count, "counts": dict(summary.counts),
            "dropped": summary.dropped, "bytes": summary.bytes, "complete": summary.complete}


def run_graph(config: ExperimentConfig, *, realtime: bool = False, executor: str = "events",
              progress: Callable[[float], None] | None = None, context: Context | None = None,
              namespace: str | None = None, record_dir=None, compression: str = "none",
              params_files: Sequence[str | Path] | None = None) -> SimulationResult:
    """Run ``config`` through the ROS graph in this process; the same result as ``simulate``.

    Parameters
    ----------
    config:
        The experiment (only the nonlinear plant model is simulated by the ROS plant).
    realtime:
        False (default): lock-step on simulated time, deterministic, as fast as the machine
        goes, equal to the pure core.  True: the plant ticks on the wall clock.
    executor:
        ``events`` (EventsExecutor), ``single`` or ``multi``.
    progress:
        Called with the fraction done about every simulated second.
    context:
        An initialized rclpy Context to use; default a private one, shut down at the end.
    namespace:
        Namespace of the four nodes (e.g. ``/left_hip``); default none, so that the topics are
        those of the standalone graph (``/measured_joint_states``, ``/joint_states``...) and a
        recording replays into one. Runs at the same time are kept apart by their ROS domain
        (``ROS_DOMAIN_ID``) or, within one domain, by distinct namespaces.
    record_dir:
        Record every topic of the graph (plus ``/clock`` and ``/parameter_events``) to
        ``record_dir/run.mcap`` and ``record_dir/metadata.yaml`` (a rosbag2 bag directory) with
        the rosbag2-compatible recorder, log_time on ``/clock`` in lock-step; the metrics then
        hold ``recording``: per-topic counts, drops, bytes.
    compression:
        Chunk compression of the recording: none, zstd or lz4.
    params_files:
        Parameter files the nodes read (``--params-file``), ``config`` having been read from
        them (:func:`~circhyd_ros.ros.node_params.experiment_from_files`): every parameter, the
        node-only ones included (watchdog timeouts, ``clock_period``, ``joint_name``...), takes
        the path it takes in ``ros2 run``; see :func:`node_overrides`.  Default: ``config`` as
        parameter overrides.

    In real time the metrics also hold ``ros_graph``: the plant's loop statistics (``skipped``:
    samples of ticks a stall made the plant miss, never published; ``lost``: published samples
    missing from the series), and the tracking figures leave out the samples the series lacks
    (``samples_missing``); in lock-step,
    ``lockstep_timeouts`` if any sample ran without its command (the run then differs from the
    pure core).
    """
    if config.plant_model != "nonlinear":
        raise ValueError(f"the ROS engine simulates the nonlinear plant only (plant_model "
                         f"{config.plant_model!r}); use the core engine for the reduced model")
    overrides = node_overrides(config, lockstep=not realtime, params_files=params_files)
    namespace = normalize_namespace(namespace)
    joint = DEFAULT_JOINT_NAME if params_files is None else graph_joint_name(params_files)   # before init
    own_context = context is None
    if own_context:
        context = Context()
        rclpy.init(context=context, args=[])
    n = config.samples
    T = config.timing.sample_period
    common = {"context": context, "namespace": namespace, "use_global_arguments": False}
    files = ["--ros-args", *(a for f in params_files for a in ("--params-file", str(f)))] if params_files else []
    nodes: list[Node] = []
    ex = None
    bag = None
    summary = None
    timeouts = 0
    try:
        recorder = GraphRecorder(n, T, joint, **common)
        nodes.append(recorder)
        filt = AngleFilter(parameter_overrides=overrides["angle_filter"], cli_args=files, **common)
        nodes.append(filt)
        ctrl = ControllerNode(parameter_overrides=overrides["controller"], cli_args=files, **common)
        nodes.append(ctrl)
        plant = PlantSimulator(parameter_overrides=overrides["plant_sim"], cli_args=files, autostart=False,
                               max_samples=n, stats_window=n, **common)
        nodes.append(plant)
        ex = make_executor(executor, context)
        for node in nodes:
            ex.add_node(node)
        arm = LifecycleClient(recorder, ctrl.get_fully_qualified_name(), ex)   # before the recorder looks for topics
        arm.require("configure", "activate", timeout=CONNECT_TIMEOUT)
        if record_dir is not None:
            from .recorder_node import graph_topics, run_recorder
            from .series_recording import run_custom_data
            engine = "ros realtime" if realtime else "ros lockstep"
            bag = run_recorder(context, record_dir, namespace=namespace, compression=compression,
                               lockstep=not realtime, custom_data=run_custom_data(config, engine))
            ex.add_node(bag.node)
            bag.start()
            bag_topics = graph_topics(namespace, lockstep=not realtime)

        def connected() -> bool:       # every reader of the loop sees its writer, and vice versa
            return (plant.connected() and recorder.connected() and filt.connected() and ctrl.connected()
                    and filt.subscribers() >= 2 and ctrl.subscribers() >= 1
                    # the writers of the topics read only when subscribed know their readers
                    and plant.truth_readers.count >= 1 and ctrl.diagnostic_readers.count >= 1
                    and (bag is None or ctrl.reference_readers.count >= 1)
                    and (bag is None or bag.connected(bag_topics)))

        if not spin_until(ex, connected, CONNECT_TIMEOUT, 0.01):
            raise RuntimeError(f"ROS graph did not connect within {CONNECT_TIMEOUT:g} s")
        freeze_startup_objects()
        plant.start()
        recorder.origin_ns = plant.origin_ns
        _spin_until_recorded(ex, context, plant, recorder, realtime, progress, T,
                             backlog=None if bag is None else (lambda: bag.writer.pending))
        series = recorder.series
        stats = plant.stats.summary(T)
        timeouts = 0 if realtime else plant.stats.timeouts
        if timeouts:
            plant.get_logger().error(f"{timeouts} lock-step timeout(s): samples ran without their command, so this "
                                     "run does not reproduce the pure core (see metrics lockstep_timeouts)")
        if bag is not None:
            bag.drain(ex)
            summary = bag.close()
        arm.require("deactivate", timeout=CONNECT_TIMEOUT)     # disarmed: 0 V (after the recording)
    finally:
        gc.unfreeze()
        if bag is not None and summary is None:
            bag.close()
        if ex is not None:
            ex.shutdown(timeout_sec=1.0)
        for node in nodes:
            node.destroy_node()
        if own_context:
            context.try_shutdown()
    # Real time: the samples of ticks the plant skipped in a stall were never published, and a
    # message may be lost; the figures are those of the samples the run holds.
    present = recorder.present["truth"] & recorder.present["diagnostics"] if realtime else None
    metrics = experiment_metrics(config, series, present)
    if timeouts:
        metrics["lockstep_timeouts"] = timeouts
    if summary is not None:
        metrics["recording"] = recording_summary(summary)
    if realtime:
        metrics["ros_graph"] = {**stats, "lost": int(stats["samples"] - min(recorder.received.values()))}
    return SimulationResult(config, series, metrics)
