"""``plant_sim``: the simulated actuator and its A/D card, owner of the 1 kHz tick.

Each sample k it publishes the A/D reading on ``measured_joint_states`` (stamp = sample time)
and, while anyone subscribes, the true state on ``plant/ground_truth``; it integrates the sample
with the command that answers it (``valve_command``, the first command after a measurement).
A real-time (default) or a lock-step (``lockstep: true``, publishes ``/clock``) scheduler decides
when samples run (:mod:`.plant_schedulers`). Every command is made safe first: non-finite or
malformed ones replaced (``invalid_command_policy``), beyond ``plant.valve_limit`` clamped, and
nulled while more than one writer drives the valve (``multiple_writers_policy``); in real time a
command watchdog on its own thread nulls the valve after ``command_timeout`` without valid
commands. Protocols, watchdogs and counters: ``docs/protocol.md``.
"""
from __future__ import annotations

import math
import time

from rclpy.clock import Clock as WallClock
from rclpy.clock_type import ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from ..core.params import PlantParameters, SensorParameters, TimingParameters
from ..core.fast.stepper import CompiledPlant
from ..core.plant import PlantState
from ..core.sensor import AngleSensor
from . import cdr
from . import interfaces as names
from .health import ERROR, WARN, LogsFinalCounters, NodeHealth, matched
from .node_params import NODE_PARAMETER_GROUPS, PlantNodeParameters
from .parameters import NodeParameters
from .plant_schedulers import LockStepScheduler, RealTimeScheduler
from .plant_step import LoopStatistics, PlantStep
from .runtime import run_node, use_realtime_priority
from .valve_guard import SILENT_WRITER_TIME, WriterGuard

NODE_NAME = "plant_sim"
#: Kinds of rejected valve command (``rejected.<reason>``).
REJECT_REASONS = ("non_finite", "malformed", "multiple_writers")
#: Other counted events.
EVENTS = ("clamped", "tick_overruns", "samples_skipped", "lockstep_timeouts", "start_resends", "resume_pending",
          "writer_conflicts")


class PlantSimulator(LogsFinalCounters, Node):
    """The plant simulator node (see the module docstring).

    Parameters
    ----------
    autostart:
        Start the loop on the first spin (real time) or once the loop is up (lock-step: see
        ``docs/protocol.md``).  False leaves it to :meth:`start` (the in-process graph starts
        after discovery).
    max_samples:
        Stop at sample index ``max_samples``: after publishing that many samples, less those of
        ticks skipped in a stall (None: run forever).
    stats_window:
        How many latency and period samples :attr:`stats` keeps.
    **kwargs:
        Passed to :class:`rclpy.node.Node` (``context``, ``namespace``, ``parameter_overrides``...).
    """

    def __init__(self, *, autostart: bool = True, max_samples: int | None = None,
                 stats_window: int = 10_000, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **NodeParameters.NODE_OPTIONS, **kwargs)
        self._params = NodeParameters.of_node(self, NODE_PARAMETER_GROUPS[NODE_NAME])
        value = self._params.value
        self._timing: TimingParameters = value(TimingParameters)
        self._local: PlantNodeParameters = value(PlantNodeParameters)
        self._plant = CompiledPlant(value(PlantParameters), self._timing)   # NonlinearPlant, compiled
        self.lockstep = self._local.lockstep
        self.stats = LoopStatistics(window=stats_window)
        self.started = False
        self.autostart = autostart
        self.done = Future()           # completed with the last of max_samples
        # The plant is the hardware: its timers run on the steady clock, whatever use_sim_time says.
        self.wall = WallClock(clock_type=ClockType.STEADY_TIME)

        qos_options = QoSOverridingOptions.with_default_policies()
        self._measured_pub = self.create_publisher(JointState, names.MEASURED_JOINT_STATES, names.LOOP_QOS,
                                                   qos_overriding_options=qos_options)
        self._truth_pub, self.truth_readers = names.MatchedReaders.publisher(
            self, Float64MultiArray, names.GROUND_TRUTH, names.LOOP_QOS, qos_overriding_options=qos_options)
        clock_pub = self.create_publisher(Clock, names.CLOCK, names.CLOCK_QOS) if self.lockstep else None
        self.writers = WriterGuard()
        self._command_sub = self.create_subscription(
            Float64, names.VALVE_COMMAND, self._on_command, names.LOOP_QOS, qos_overriding_options=qos_options,
            raw=True, event_callbacks=SubscriptionEventCallbacks(matched=self._on_writers_matched))
        self.step = PlantStep(self._plant, AngleSensor(value(SensorParameters)),
                              names.period_ns(self._timing.sample_period),
                              (self._measured_pub, self._truth_pub, self.truth_readers, clock_pub), self.stats,
                              self._local.joint_name, max_samples, on_finish=self._finished)
        self.step.clock_every = self._samples_per_clock()
        self.scheduler = (LockStepScheduler if self.lockstep else RealTimeScheduler)(self, self.step)
        self.command_watchdog = self.scheduler.watchdog
        self.health = NodeHealth(self, input_name=names.VALVE_COMMAND, reasons=REJECT_REASONS, events=EVENTS,
                                 warn_events=("clamped", "lockstep_timeouts"),
                                 period=self._local.diagnostics_period, sample_period=self._timing.sample_period,
                                 watchdog=self.command_watchdog, extra=self._diagnostic_values,
                                 conditions=self._writer_problems)
        if autostart and not self.lockstep:
            # Start on the first spin, not now: sample 0's stamp is then the instant the ticks begin.
            self._start_timer = self.create_timer(1.0e-3, self._start_once, clock=self.wall)
        use_realtime_priority(self, self._local.realtime_priority)
        mode = (f"lock-step (sim time, /clock every {self.step.clock_every} samples)" if self.lockstep
                else "real time")
        self.get_logger().info(f"plant_sim ready: {mode}, sample period {self._timing.sample_period:g} s, "
                               f"joint {self._local.joint_name!r}")

    # -- public --------------------------------------------------------------------------
    @property
    def sample_index(self) -> int:
        """Index of the last published sample."""
        return self.step.k

    @property
    def finished(self) -> bool:
        """Whether the last of max_samples was published (:attr:`done` is complete)."""
        return self.done.done()

    @property
    def max_samples(self) -> int | None:
        return self.step.max_samples

    @max_samples.setter
    def max_samples(self, value: int | None) -> None:
        self.step.max_samples = value

    @property
    def sample_period(self) -> float:
        """timing.sample_period (s)."""
        return self._timing.sample_period

    @property
    def origin_ns(self) -> int:
        """Stamp of sample 0 in nanoseconds (0 in lock-step)."""
        return self.step.origin_ns

    @property
    def _state(self) -> PlantState:
        """Ground truth now (the pure core's state after the last integrated sample)."""
        return self.step.state

    @property
    def _command(self) -> float:
        """The command the valve holds (V)."""
        return self.step.command

    def connected(self) -> bool:
        """Whether a filter listens and a controller talks."""
        return self._measured_pub.get_subscription_count() > 0 and self._command_sub.get_publisher_count() > 0

    def loop_visible(self) -> bool:
        """Whether the ROS graph shows the loop through filter and controller: a node that reads
        measured_joint_states and writes joint_states, and a node that writes valve_command and
        reads joint_states (rclpy expands and remaps the names as for this node's own endpoints).
        Endpoints in the graph do not prove that the filter's writer has matched the controller's
        reader: a heuristic that makes a start before that unlikely, not impossible."""
        measured, estimate, command = names.MEASURED_JOINT_STATES, names.JOINT_STATES, names.VALVE_COMMAND

        def nodes(endpoints) -> set[tuple[str, str]]:
            return {(e.node_namespace, e.node_name) for e in endpoints}

        estimate_writers = nodes(self.get_publishers_info_by_topic(estimate))
        estimate_readers = nodes(self.get_subscriptions_info_by_topic(estimate))
        return (bool(nodes(self.get_subscriptions_info_by_topic(measured)) & estimate_writers)
                and bool(nodes(self.get_publishers_info_by_topic(command)) & estimate_readers))

    def _start_once(self) -> None:
        self._start_timer.cancel()
        self.start()

    def start(self) -> None:
        """Publish sample 0 and start the scheduler (in real time, its tick timer)."""
        if self.started:
            return
        self._apply_changes()
        self.started = True
        step = self.step
        step.k = 0
        # Stamps: sim time from 0 in lock-step; the node's ROS time at the start otherwise.
        step.origin_ns = 0 if self.lockstep else self.get_clock().now().nanoseconds
        now = time.monotonic_ns()
        self.truth_readers.refresh()
        self.writers.matched(self._command_sub.get_publisher_count())
        step.publish()
        self.scheduler.start(now)

    def destroy_node(self) -> None:
        scheduler = getattr(self, "scheduler", None)     # None if the constructor failed before it
        if scheduler is not None:
            scheduler.stop()
        super().destroy_node()

    # -- loop ----------------------------------------------------------------------------
    def _apply_changes(self) -> None:
        for cls, group in self._params.take_changes().items():
            if cls is PlantParameters:
                self._plant.set_params(group)
            elif cls is SensorParameters:
                self.step.sensor.set_params(group)
            elif cls is TimingParameters:
                self._timing = group
            elif cls is PlantNodeParameters:
                self._local = group
                self.scheduler.set_timeouts(group)
                self.step.clock_every = self._samples_per_clock()
                self.step.set_joint(group.joint_name)

    def _samples_per_clock(self) -> int:
        """Lock-step: /clock goes out every this many samples (clock_period in whole samples, >= 1)."""
        return max(1, round(self._local.clock_period / self._timing.sample_period))

    def _finished(self, k: int) -> None:
        if not self.done.done():
            self.done.set_result(k)
        self.scheduler.stop()

    def _valid_command(self, u: float | None, malformed: str = "") -> float:
        """``u`` made safe to apply: non-finite or malformed (None, ``malformed`` says why)
        replaced per the policy, beyond the limit clamped."""
        if u is None or not math.isfinite(u):
            self.stats.rejected += 1
            policy = self._local.invalid_command_policy
            replacement = self.step.command if policy == "hold" else 0.0
            reason, what = (("malformed", f"malformed valve command ({malformed})") if u is None
                            else ("non_finite", f"non-finite valve command {u!r}"))
            self.health.reject(reason, f"{what} replaced by {replacement:g} V (invalid_command_policy {policy})")
            return replacement
        limit = self._plant.params.valve_limit
        if abs(u) > limit:
            self.stats.clamped += 1
            clamped = math.copysign(limit, u)
            self.health.event("clamped", detail=f"valve command {u:g} V beyond plant.valve_limit, clamped to "
                                                f"{clamped:g} V")
            return clamped
        return u

    def _on_writers_matched(self, info) -> None:
        """The matched event of the valve_command subscription: how many writers it has."""
        self.writers.matched(info.current_count)

    def _report_conflict(self) -> None:
        policy = self._local.multiple_writers_policy
        self.health.event("writer_conflicts", detail=(
            f"{self.writers.writers} {names.VALVE_COMMAND} writers matched: "
            + ("valve at null while more than one drives it" if policy == "null"
               else "commands obeyed (multiple_writers_policy report)")), level="error")

    def _writer_conflict(self, now: int) -> bool:
        """Whether this command is to be nulled for a second writer (see :class:`.valve_guard.WriterGuard`)."""
        return self.writers.check(now) and self._local.multiple_writers_policy == "null"

    def _on_command(self, data: bytes) -> None:
        """A serialized valve_command message."""
        now = time.monotonic_ns()
        if not self.started:
            return                    # nothing to answer yet
        started = self.health.begin()
        self._apply_changes()         # all at once, before anything of this input reads a parameter
        step = self.step
        try:
            u, why = cdr.decode_float64(data), ""
        except cdr.MalformedMessage as exc:
            u, why = None, str(exc)
        valid = u is not None and math.isfinite(u)
        self.writers.command(now)
        if not step.awaiting and self.writers.extra_command(math.nan if u is None else u, now):
            self._report_conflict()   # a second command within a sample, from a second writer
        u = self._valid_command(u, why)
        if self._writer_conflict(now):
            self.health.reject("multiple_writers", f"{self.writers.writers} writers: valve command {u:g} V "
                                                   "replaced by 0 V (multiple_writers_policy null)", level="error")
            u, valid = 0.0, False
        u = self.scheduler.command(u, valid, now)
        if not step.awaiting:
            # A second command within one sample: it acts from the start of the next sample.
            self.stats.extra += 1
            step.hold(u)
            self.health.end(started)
            return
        step.awaiting = False
        self.stats.answers += 1
        self.stats.in_time += 1
        self.stats.latency_ns.append(now - step.published_ns)
        self.scheduler.answer(u, now)
        self.health.end(started)

    def _on_tick(self) -> None:
        """Real time: the tick timer's callback (one sample)."""
        self.scheduler.on_tick()

    def _writer_problems(self) -> list[tuple[int, str]]:
        """More than one valve_command writer: ERROR while a conflict is on, WARN for a silent one."""
        writers = self.writers
        if writers.writers <= 1:
            return []
        if writers.check():
            what = ("valve at null" if self._local.multiple_writers_policy == "null"
                    else "commands obeyed (multiple_writers_policy report)")
            return [(ERROR, f"{writers.writers} {names.VALVE_COMMAND} writers drive the valve: {what}")]
        return [(WARN, f"{writers.writers} {names.VALVE_COMMAND} writers matched, one writing (the others "
                       f"silent for {SILENT_WRITER_TIME:g} s: killed ones within their lease?)")]

    def _diagnostic_values(self) -> dict[str, object]:
        """The plant's own values in its /diagnostics status (loop timing of the recent samples)."""
        period = self._timing.sample_period
        last = int(max(self._local.diagnostics_period, 1.0) / period) + 1
        values: dict[str, object] = dict(self.stats.summary(period, last=last))
        values["started"] = self.started
        values["subscribers"] = matched(self._measured_pub)
        values["command_writers"] = self.writers.writers
        values["last_stamp_ns"] = self.step.stamp_ns if self.started else 0
        values["mode"] = "lock-step" if self.lockstep else "real time"
        values["applied_command_v"] = self.step.command
        if self.lockstep:
            values["watchdog"] = "off (lock-step: lockstep_timeout)"
        else:
            values["command_timeout_s"] = self._local.command_timeout
        return values


def main(args=None) -> int:
    """Entry point of ``plant_sim``."""
    return run_node(PlantSimulator, args)


if __name__ == "__main__":
    raise SystemExit(main())
