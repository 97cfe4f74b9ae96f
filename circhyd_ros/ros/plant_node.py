"""``plant_sim``: the simulated actuator and its A/D card, owner of the 1 kHz tick.

Each sample k it publishes the A/D reading on ``measured_joint_states`` (stamp = sample time)
and then, while anyone subscribes, the true state on ``plant/ground_truth``; it integrates the
sample with the command that answers it (``valve_command``).  Commands are matched to samples
by order: the first command after a measurement answers it.  The plant's timers run on the
steady clock whatever ``use_sim_time`` says (it is the hardware, and the source of ``/clock``).

* Real time (``lockstep: false``, default): a wall timer ticks at 1/timing.sample_period.  A
  command arriving d seconds after sample k's instant (tick k's place on the timer's grid, which
  the tick itself follows by its wake-up) switches the valve d into sample k (a sub-step of the
  plant's RK4); the sample is integrated as soon as its command is known, so the next tick only
  reads the sensor and publishes.  If no command arrived by the next tick the sample runs with
  the last command and is counted late; a second command within a sample acts from the start of
  the next one.  Stamps are ROS time at the start plus k samples, k the index of the tick on the
  timer's grid: a tick the process misses altogether (a stall of more than a period; rcl timers
  skip missed periods, ``tick_overruns`` counts the late ticks) is still simulated, as the
  hardware would have moved on, with the command held, but never published (``samples_skipped``):
  the next tick publishes the sample of its own time, and the filter and controller see a gap in
  the stamps (beyond their ``max_missed_samples`` the filter re-initialises its estimator and the
  controller clears the law's memory).  At most :data:`MAX_CATCH_UP` s of skipped samples are
  simulated at once; the physics pauses for the rest of a longer stall (logged).
* Lock-step (``lockstep: true``): sample k+1 is computed only when the command answering k has
  arrived, applied at t_k + timing.computation_delay exactly as the pure core does; stamps are
  k * sample_period from 0 and ``/clock`` is published before every sample whose time is a multiple
  of ``clock_period`` (rounded to whole samples; 10 ms, every 10th sample, by default), so the other
  nodes run on sim time (``use_sim_time: true``).  A command that does not come within
  ``lockstep_timeout`` s of wall time is reported (ERROR) and the sample proceeds with the valve
  at null; should that command still come, it is taken as the answer to a later sample
  (valve_command carries no stamp), so the loop lags one sample from then on and the run no
  longer reproduces the pure core (``run_graph`` warns and reports the timeouts).
  Started on its own in lock-step, the plant waits for the whole loop before it publishes sample
  0: its own links (a reader of ``measured_joint_states``, a writer of ``valve_command``) and the
  filter -> controller link, seen in the ROS graph as a node that reads ``measured_joint_states``
  and writes ``joint_states`` and a node that writes ``valve_command`` and reads ``joint_states``,
  on two consecutive checks (names remapped as the plant's own).  If the graph never shows that
  link (``joint_states`` remapped on the filter and controller only) the plant starts anyway
  :data:`CHAIN_WAIT` s after its own links are up, with a warning.  The graph shows endpoints, not
  whether two of them matched: between participants the controller's reader can match the
  filter's writer a hundred ms and more after the plant sees both
  (``benchmarks/bench_discovery.py``).  So until the loop has answered once, sample 0 goes out
  again every :data:`START_RESEND` s (the same bytes; the filter answers a re-send with the same
  estimate, the controller with the same command) instead of timing out, and the run starts at
  t = 0 whenever the loop is up (``start_resends``, logged as a warning once the wait exceeds
  ``lockstep_timeout``, which counts from the first answer on).  After the first answer
  to a re-sent sample 0, sample 1 waits :data:`START_RESEND` s for the answers to the other
  copies (counted in ``extra``), so that none is taken as the answer to sample 1.

``valve_command`` is taken and ``measured_joint_states``, ``plant/ground_truth`` and ``/clock``
published as serialized bytes (:mod:`.cdr`; ordinary messages on the wire).

Bad commands and faults (throttled warnings, at most one line per kind and second; counters on
``/diagnostics`` and in :attr:`PlantSimulator.health`):

* a non-finite command (NaN, +-inf) is rejected (``rejected.non_finite``), and so are bytes that
  are not a Float64 (``rejected.malformed``); either is replaced per
  ``invalid_command_policy``: ``hold`` the last valid command (default) or ``null`` (0 V); it
  does not feed the command watchdog, so a stream of them nulls the valve after
  ``command_timeout``;
* a command beyond ``plant.valve_limit`` is clamped to it and counted (``clamped``);
* command watchdog (real time): with no valid command for ``command_timeout`` s (steady clock,
  checked at every tick, a timer independent of the commands) the valve goes to null and stays
  there (``watchdog: tripped``, level ERROR, ``watchdog_trips``) until valid commands have
  answered ``command_resume_samples`` consecutive samples (``watchdog_resumes``); the commands
  before that are counted (``resume_pending``) and the valve stays at null meanwhile, so that a
  late command of a dead controller cannot move it.  Before the first command the valve is at
  null (``waiting``).  In lock-step the plant waits for each command instead
  (``lockstep_timeout``, then null).

Loop timing (answers in time, latency, period jitter, tick overruns) and these counters are
reported once per ``diagnostics_period`` on ``/diagnostics`` as ``"<node>: loop"``.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from rclpy.clock import Clock as WallClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray

from ..core.metrics import percentiles
from ..core.params import PlantParameters, SensorParameters, TimingParameters
from ..core.plant import NonlinearPlant, PlantState
from ..core.sensor import AngleSensor
from . import cdr
from . import interfaces as names
from .health import LogsFinalCounters, NodeHealth, Watchdog, matched
from .node_params import NODE_PARAMETER_GROUPS, PlantNodeParameters
from .parameters import NodeParameters
from .runtime import run_node, use_realtime_priority

NODE_NAME = "plant_sim"
#: Real time: the longest stall (s) whose skipped ticks are simulated; the physics pauses for the rest.
MAX_CATCH_UP = 1.0
#: Lock-step: until the loop has answered once, sample 0 goes out again after this many wall seconds
#: without an answer (a filter answers the re-sent bytes with its estimate again), instead of
#: timing out: the run starts at its first answer.
START_RESEND = 0.25
#: Lock-step autostart: wall seconds the plant waits, once its own links are up, for the graph to
#: show the filter -> controller link before it starts without it (see the module docstring).
CHAIN_WAIT = 5.0
#: Lock-step autostart: consecutive checks (one per lock-step watchdog period, 50 ms by default)
#: that must see the whole loop: time for the filter's writer and the controller's reader, both
#: in the graph, to match each other too.
CHAIN_CHECKS = 2


class SampleWindow:
    """The most recent ``capacity`` integer samples, a ring buffer: an append allocates nothing,
    and the recent samples come back as one array (for percentiles)."""

    def __init__(self, capacity: int):
        self._data = np.zeros(max(int(capacity), 1), dtype=np.int64)
        self._next = 0               # where the next sample goes
        self._count = 0

    def append(self, value: int) -> None:
        i = self._next
        self._data[i] = value
        i += 1
        self._next = 0 if i == self._data.size else i
        if self._count < self._data.size:
            self._count += 1

    def __len__(self) -> int:
        return self._count

    def recent(self, n: int | None = None) -> np.ndarray:
        """The last ``n`` samples (default: all those kept), oldest first."""
        n = self._count if n is None else min(n, self._count)
        end = self._next
        if n <= end:
            return self._data[end - n:end]
        return np.concatenate((self._data[end - n:], self._data[:end]))      # wraps around


@dataclass
class LoopStatistics:
    """Counters and recent timing samples of the plant's loop (nanoseconds)."""

    window: int = 120_000
    samples: int = 0              # measurements published
    answers: int = 0              # commands received as the answer to a sample
    in_time: int = 0              # answers before the next tick (real time) / before the timeout
    late: int = 0                 # samples run without their answer (real time)
    extra: int = 0                # commands beyond one per sample
    timeouts: int = 0             # lock-step samples that proceeded without an answer
    rejected: int = 0             # non-finite commands
    clamped: int = 0              # commands beyond the valve limit, clamped
    overruns: int = 0             # ticks more than half a period late (real time)
    skipped: int = 0              # samples of ticks the process missed: not published (real time)
    paused: int = 0               # of those, beyond MAX_CATCH_UP at once: not simulated either
    latency_ns: SampleWindow = field(init=False)
    period_ns: SampleWindow = field(init=False)

    def __post_init__(self):
        self.latency_ns = SampleWindow(self.window)
        self.period_ns = SampleWindow(self.window)

    def summary(self, period: float, last: int | None = None) -> dict[str, float]:
        """Counts, the in-time fraction and latency / jitter percentiles (us) of the ``last`` samples."""
        out: dict[str, float] = {k: getattr(self, k) for k in
                                 ("samples", "answers", "in_time", "late", "extra", "timeouts", "rejected",
                                  "clamped", "overruns", "skipped", "paused")}
        out["in_time_fraction"] = self.in_time / self.samples if self.samples else math.nan

        jitter = np.abs(self.period_ns.recent(last) - period * 1e9)
        for key, data in (("latency", self.latency_ns.recent(last)), ("jitter", jitter)):
            p50, p99 = percentiles(data, (50, 99))
            out[f"{key}_p50_us"], out[f"{key}_p99_us"] = p50 * 1e-3, p99 * 1e-3
        return out


class PlantSimulator(LogsFinalCounters, Node):
    """The plant simulator node (see the module docstring).

    Parameters
    ----------
    autostart:
        Start the loop on the first spin (real time) or once the loop is up (lock-step: see the
        module docstring).  False leaves it to :meth:`start` (the in-process graph starts after
        discovery).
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
        self._plant = NonlinearPlant(value(PlantParameters), self._timing)
        self._sensor = AngleSensor(value(SensorParameters))
        self.lockstep = self._local.lockstep
        self._period_ns = names.period_ns(self._timing.sample_period)
        self._clock_every = self._samples_per_clock()
        self.max_samples = max_samples
        self.stats = LoopStatistics(window=stats_window)

        qos_options = QoSOverridingOptions.with_default_policies()
        self._measured_pub = self.create_publisher(JointState, names.MEASURED_JOINT_STATES, names.LOOP_QOS,
                                                   qos_overriding_options=qos_options)
        self._truth_pub, self.truth_readers = names.MatchedReaders.publisher(
            self, Float64MultiArray, names.GROUND_TRUTH, names.LOOP_QOS, qos_overriding_options=qos_options)
        self._clock_pub = (self.create_publisher(Clock, names.CLOCK, names.CLOCK_QOS) if self.lockstep
                           else None)
        self._command_sub = self.create_subscription(Float64, names.VALVE_COMMAND, self._on_command,
                                                     names.LOOP_QOS, qos_overriding_options=qos_options, raw=True)
        self._truth_codec = cdr.LabelledArrayCodec(names.GROUND_TRUTH_FIELDS)
        self._measured_codec = cdr.JointStateCodec([self._local.joint_name], ("position",))

        self._state: PlantState = self._plant.state()
        self._command = 0.0            # last valid command (V)
        self._k = 0                    # index of the last published sample
        self._origin_ns = 0            # stamp of sample 0
        self._awaiting = False         # the last published sample has no answer yet
        self._published_ns = 0         # monotonic instant of the last publication
        self._sample_0_ns = 0          # monotonic instant of the start (sample 0's first publication)
        self._measured_bytes = b""     # the last sample published on measured_joint_states, serialized
        self._settle_until_ns = 0      # lock-step, after re-sends of sample 0: sample 1 waits until then
        self._tick_ns = 0              # monotonic instant of the last tick (real time)
        self._tick_1_ns = 0            # monotonic instant tick 1 (sample 1) is due, on the timer's grid
        self._sample_ns = 0            # monotonic instant of the current sample, on that grid
        self.started = False
        self.done = Future()           # completed with the last of max_samples
        self._tick_timer = None
        self._watchdog = None
        self._autostart = autostart
        self._links_up_ns: int | None = None   # lock-step autostart: since when connected() holds
        self._chain_seen = 0                    # lock-step autostart: consecutive checks seeing the loop
        # The plant is the hardware: its timers run on the steady clock, whatever use_sim_time says.
        self._wall = WallClock(clock_type=ClockType.STEADY_TIME)
        self.command_watchdog = Watchdog(self._local.command_timeout)
        self._resume_streak = 0        # consecutive samples answered by a valid command while tripped
        self.health = NodeHealth(self, input_name=names.VALVE_COMMAND, reasons=("non_finite", "malformed"),
                                 events=("clamped", "tick_overruns", "samples_skipped", "lockstep_timeouts",
                                         "start_resends", "resume_pending"),
                                 warn_events=("clamped", "lockstep_timeouts"),
                                 period=self._local.diagnostics_period, sample_period=self._timing.sample_period,
                                 watchdog=None if self.lockstep else self.command_watchdog,
                                 extra=self._diagnostic_values)
        if self.lockstep:
            self._start_lockstep_watchdog()
        if autostart and not self.lockstep:
            # Start on the first spin, not now: sample 0's stamp is then the instant the ticks begin.
            self._start_timer = self.create_timer(1.0e-3, self._start_once, clock=self._wall)
        use_realtime_priority(self, self._local.realtime_priority)
        mode = (f"lock-step (sim time, /clock every {self._clock_every} samples)" if self.lockstep
                else "real time")
        self.get_logger().info(f"plant_sim ready: {mode}, sample period {self._timing.sample_period:g} s, "
                               f"joint {self._local.joint_name!r}")

    # -- public --------------------------------------------------------------------------
    @property
    def sample_index(self) -> int:
        """Index of the last published sample."""
        return self._k

    @property
    def finished(self) -> bool:
        """Whether the last of max_samples was published (:attr:`done` is complete)."""
        return self.done.done()

    @property
    def sample_period(self) -> float:
        """timing.sample_period (s)."""
        return self._timing.sample_period

    @property
    def origin_ns(self) -> int:
        """Stamp of sample 0 in nanoseconds (0 in lock-step)."""
        return self._origin_ns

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

    def _ready_to_start(self) -> bool:
        """Lock-step autostart: the loop is up (see the module docstring), or the plant's own links
        have been up for CHAIN_WAIT s without the graph showing the rest of it."""
        if not self.connected():
            self._links_up_ns, self._chain_seen = None, 0
            return False
        now = time.monotonic_ns()
        if self._links_up_ns is None:
            self._links_up_ns = now
        if self.loop_visible():
            self._chain_seen += 1
            if self._chain_seen >= CHAIN_CHECKS:
                self.get_logger().info("lock-step: filter and controller connected (the loop is up), starting at t = 0")
                return True
            return False
        self._chain_seen = 0
        if now - self._links_up_ns >= CHAIN_WAIT * 1e9:
            self.get_logger().warning(
                f"lock-step: a filter reads {names.MEASURED_JOINT_STATES} and a controller writes "
                f"{names.VALVE_COMMAND}, but after {CHAIN_WAIT:g} s the graph still shows no node passing "
                f"{self.resolve_topic_name(names.JOINT_STATES)} from one to the other (remapped on those nodes "
                "only?): starting anyway (sample 0 goes out again until the loop answers it)")
            return True
        return False

    def _start_once(self) -> None:
        self._start_timer.cancel()
        self.start()

    def start(self) -> None:
        """Publish sample 0 and, in real time, start the tick timer."""
        if self.started:
            return
        self._apply_changes()
        self.started = True
        self._k = 0
        # Stamps: sim time from 0 in lock-step; the node's ROS time at the start otherwise.
        self._origin_ns = 0 if self.lockstep else self.get_clock().now().nanoseconds
        self._tick_ns = self._sample_0_ns = time.monotonic_ns()
        self.truth_readers.refresh()
        self._publish_sample()
        if not self.lockstep:
            self._tick_timer = self.create_timer(self._timing.sample_period, self._on_tick, clock=self._wall)
            self._tick_1_ns = time.monotonic_ns() + self._tick_timer.time_until_next_call()
            self._sample_ns = self._tick_1_ns - self._period_ns

    def _due_sample(self, now: int) -> int:
        """Real time, at a tick (``now``): the index of this tick's sample on the timer's grid. The
        instant of the timer's next call is exact (rcl keeps it on the grid, skipping missed periods);
        ``now``, the callback's, is late by the wake-up."""
        until = self._tick_timer.time_until_next_call()
        if until is None:
            return self._k + 1
        return round((now + until - self._tick_1_ns) / self._period_ns)

    # -- loop ----------------------------------------------------------------------------
    def _apply_changes(self) -> None:
        for cls, group in self._params.take_changes().items():
            if cls is PlantParameters:
                self._plant.set_params(group)
            elif cls is SensorParameters:
                self._sensor.set_params(group)
            elif cls is TimingParameters:
                self._timing = group
            elif cls is PlantNodeParameters:
                timeout_changed = group.lockstep_timeout != self._local.lockstep_timeout
                self._local = group
                if self.lockstep and timeout_changed:
                    self._start_lockstep_watchdog()
                self._clock_every = self._samples_per_clock()
                self._measured_codec = cdr.JointStateCodec([group.joint_name], ("position",))
                self.command_watchdog.set_timeout(group.command_timeout)

    def _start_lockstep_watchdog(self) -> None:
        """(Re)start the timer that starts the lock-step loop and checks lockstep_timeout (at a
        quarter of it, at most every 50 ms)."""
        if self._watchdog is not None:
            self.destroy_timer(self._watchdog)
        period = min(0.05, self._local.lockstep_timeout / 4.0)
        self._watchdog = self.create_timer(period, self._on_watchdog, clock=self._wall)

    def _samples_per_clock(self) -> int:
        """Lock-step: /clock goes out every this many samples (clock_period in whole samples, >= 1)."""
        return max(1, round(self._local.clock_period / self._timing.sample_period))

    def _advance(self, command: float, delay: float) -> None:
        """Integrate the current sample with ``command`` switched ``delay`` s into it (the
        parameter changes were taken at the start of the input that calls this)."""
        self._state = self._plant.step(command, delay)
        self._command = command

    def _publish_sample(self) -> None:
        if self.max_samples is not None and self._k >= self.max_samples:
            self._finish()
            return
        sec, nanosec = divmod(self._origin_ns + self._k * self._period_ns, 1_000_000_000)
        s = self._state
        if self._clock_pub is not None and self._k % self._clock_every == 0:
            self._clock_pub.publish(cdr.encode_clock(sec, nanosec))
        y = self._sensor.read(s.angle)
        data = self._measured_bytes = self._measured_codec.pack(sec, nanosec, "", (y,))
        self._awaiting = True
        self._published_ns = time.monotonic_ns()
        self._measured_pub.publish(data)
        if self.truth_readers:                              # off the critical path, and only if read
            self._truth_pub.publish(self._truth_codec.pack((
                sec, nanosec, s.angle, s.velocity, s.acceleration, s.pressure_1, s.pressure_2,
                s.load_torque, s.spool_position, s.applied_command, y)))
        self.stats.samples += 1

    def _finish(self) -> None:
        if not self.done.done():
            self.done.set_result(self._k)
        self._awaiting = False
        if self._tick_timer is not None:
            self._tick_timer.cancel()

    def _valid_command(self, u: float | None, malformed: str = "") -> float:
        """``u`` made safe to apply: non-finite or malformed (None, ``malformed`` says why)
        replaced per the policy, beyond the limit clamped."""
        if u is None or not math.isfinite(u):
            self.stats.rejected += 1
            policy = self._local.invalid_command_policy
            replacement = self._command if policy == "hold" else 0.0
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

    def _on_command(self, data: bytes) -> None:
        """A serialized valve_command message."""
        now = time.monotonic_ns()
        if not self.started:
            return                    # nothing to answer yet
        started = self.health.begin()
        self._apply_changes()         # all at once, before anything of this input reads a parameter
        try:
            u, why = cdr.decode_float64(data), ""
        except cdr.MalformedMessage as exc:
            u, why = None, str(exc)
        valid = u is not None and math.isfinite(u)
        u = self._valid_command(u, why)
        if valid and self.command_watchdog.tripped:
            u = self._resuming(u, now)
        elif valid:
            self.command_watchdog.feed(now)
        elif self._awaiting:
            self._resume_streak = 0   # an invalid answer breaks a run of consecutive valid ones
        if not self._awaiting:
            # A second command within one sample: it acts from the start of the next sample.
            self.stats.extra += 1
            self._command = u
            self._plant.hold(u)
            self._state = self._plant.state()
            self.health.end(started)
            return
        self._awaiting = False
        self.stats.answers += 1
        self.stats.in_time += 1
        self.stats.latency_ns.append(now - self._published_ns)
        if self.lockstep:
            self._advance(u, self._timing.computation_delay)
            if self._k == 0 and self.health.events["start_resends"]:
                # Answers to the copies of sample 0 may still come: sample 1 waits for them (they
                # are then counted as commands beyond one per sample, not taken as its answer).
                self._settle_until_ns = now + round(START_RESEND * 1e9)
            else:
                self._k += 1
                self._publish_sample()
        else:
            # Integrate the sample now that its input is known; the next tick only publishes.
            delay = min(max((now - self._sample_ns) * 1e-9, 0.0), self._timing.sample_period)
            self._advance(u, delay)
        self.health.end(started)

    def _resuming(self, u: float, now: int) -> float:
        """A valid command while the command watchdog is tripped: what the valve gets (see the
        module docstring).  Only a command answering the current sample extends the streak."""
        if self._awaiting:
            self._resume_streak += 1
        needed = self._local.command_resume_samples
        if self._resume_streak < needed:
            self.health.event("resume_pending", detail=(
                f"valid valve command while the watchdog is tripped: valve kept at null until commands answer "
                f"{needed} consecutive samples ({self._resume_streak} so far)"), level="info")
            return 0.0
        self._resume_streak = 0
        self.command_watchdog.feed(now)
        self.health.log.info("watchdog_resume", f"valve commands are back for {needed} consecutive samples: "
                                                f"watchdog cleared ({self.command_watchdog.trips} trip(s) so far)")
        return u

    def _on_tick(self) -> None:
        now = time.monotonic_ns()
        due = self._due_sample(now)
        self._apply_changes()
        period = now - self._tick_ns
        self.stats.period_ns.append(period)
        if period > 1.5 * self._period_ns:
            self.stats.overruns += 1
            self.health.event("tick_overruns")
        self._tick_ns = now
        if self.command_watchdog.check(now):
            self._command = 0.0
            self.health.log.error("watchdog", f"no valid valve command for {self._local.command_timeout:g} s: "
                                              "valve at null until commands return "
                                              f"({self.command_watchdog.trips} trip(s) so far)")
        if self._awaiting:            # no answer: the sample runs with the last command
            self._resume_streak = 0
            self.stats.late += 1
            self.health.missed_deadlines += 1
            self._advance(self._command, 0.0)
        skipped = max(due - self._k - 1, 0)          # ticks the timer skipped: the process stalled
        if self.max_samples is not None:
            skipped = min(skipped, max(self.max_samples - self._k - 1, 0))
        if skipped:
            self._catch_up(skipped)
        self._k += 1
        self._sample_ns = self._tick_1_ns + (self._k - 1) * self._period_ns
        self._publish_sample()

    def _catch_up(self, skipped: int) -> None:
        """Simulate the samples of ``skipped`` ticks the process missed, with the command held (the
        hardware would have moved on), and count them; they are never published."""
        simulated = min(skipped, round(MAX_CATCH_UP / self._timing.sample_period))
        for _ in range(simulated):
            self._advance(self._command, 0.0)
        self._k += skipped
        self.stats.skipped += skipped
        self.stats.paused += skipped - simulated
        self.health.event("samples_skipped", skipped, detail=(
            f"{skipped} tick(s) missed (the process stalled for {skipped * self._timing.sample_period * 1e3:.0f} ms "
            "or more): their samples simulated with the command held, not published"
            + ("" if simulated == skipped else f"; the physics paused for the {skipped - simulated} beyond "
               f"{MAX_CATCH_UP:g} s")))

    def _on_watchdog(self) -> None:
        if not self.started:
            if self._autostart and self._ready_to_start():
                self.start()
            return
        self._apply_changes()         # a plant waiting for a command is between two samples
        if self._settle_until_ns:
            if time.monotonic_ns() >= self._settle_until_ns:
                self._settle_until_ns = 0
                self._k += 1
                self._publish_sample()
            return
        if self._awaiting and not self.finished:
            waited = (time.monotonic_ns() - self._published_ns) * 1e-9
            if self.stats.answers == 0 and self._k == 0:
                if waited >= START_RESEND:
                    self._resend_sample_0()
            elif waited > self._local.lockstep_timeout:
                self.stats.timeouts += 1
                self.health.event("lockstep_timeouts", detail=(
                    f"lock-step: no command for sample {self._k} within {self._local.lockstep_timeout:g} s; "
                    "proceeding with the valve at null. Should that command still come, it is taken as the "
                    "answer to a later sample (valve_command carries no stamp): the run then lags one sample "
                    "and no longer reproduces the pure core"), level="error")
                self._awaiting = False
                self._advance(0.0, self._timing.computation_delay)
                self._k += 1
                self._publish_sample()

    def _resend_sample_0(self) -> None:
        """Lock-step, before the first answer: sample 0 again, the same bytes (the filter answers a
        re-send with the same estimate). A late joiner of the loop (a controller whose reader had
        not matched the filter's writer yet) then still gets it, and the run starts at t = 0."""
        now = time.monotonic_ns()
        waited = (now - self._sample_0_ns) * 1e-9
        if waited <= self._local.lockstep_timeout:
            level, why = "info", "filter and controller not matched yet?"
        else:             # by now a mismatch is unlikely: the filter or the controller drops it?
            level, why = "warning", ("see the filter's and the controller's rejected.* counters on /diagnostics "
                                     "(joint_name, position limits)")
        self.health.event("start_resends", detail=(
            f"lock-step: no answer to sample 0 for {waited:.2f} s ({why}): sample 0 sent again, every "
            f"{START_RESEND:g} s until the loop answers; lockstep_timeout counts from the first answer on"),
            level=level)
        self._published_ns = now
        self._measured_pub.publish(self._measured_bytes)

    def _diagnostic_values(self) -> dict[str, object]:
        """The plant's own values in its /diagnostics status (loop timing of the recent samples)."""
        period = self._timing.sample_period
        last = int(max(self._local.diagnostics_period, 1.0) / period) + 1
        values: dict[str, object] = dict(self.stats.summary(period, last=last))
        values["started"] = self.started
        values["subscribers"] = matched(self._measured_pub)
        values["last_stamp_ns"] = self._origin_ns + self._k * self._period_ns if self.started else 0
        values["mode"] = "lock-step" if self.lockstep else "real time"
        values["applied_command_v"] = self._command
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
