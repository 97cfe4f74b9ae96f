"""The plant's sample, one home for both schedulers: plant and A/D card integrated, read, published.

:class:`PlantStep` is what a sample of the simulated hardware does (the pure core's
:class:`~circhyd_ros.core.plant.NonlinearPlant` and :class:`~circhyd_ros.core.sensor.AngleSensor`,
plus the serialized publication of the reading, the ground truth and, in lock-step, ``/clock``);
:class:`LoopStatistics` counts and times it. When each sample runs is the schedulers' business
(:mod:`.plant_schedulers`, ``docs/protocol.md``).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..core.metrics import percentiles
from ..core.plant import NonlinearPlant, PlantState
from ..core.sensor import AngleSensor
from . import cdr
from . import interfaces as names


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


class PlantStep:
    """One sample of the simulated hardware: integrate the plant, read the sensor, publish.

    Parameters
    ----------
    plant, sensor:
        The pure core's plant and A/D card (their parameters change between samples).
    period_ns:
        The sample period.
    publishers:
        ``(measured, truth, truth_readers, clock)``: the ``measured_joint_states`` and
        ``plant/ground_truth`` publishers, the ground truth's :class:`~.interfaces.MatchedReaders`
        and the ``/clock`` publisher (None in real time).
    stats:
        The loop's counters.
    max_samples:
        Stop at this sample index (None: never); ``on_finish`` is called then.
    """

    def __init__(self, plant: NonlinearPlant, sensor: AngleSensor, period_ns: int, publishers: tuple,
                 stats: LoopStatistics, joint_name: str, max_samples: int | None = None,
                 on_finish: Callable[[int], None] = lambda k: None):
        self.plant = plant
        self.sensor = sensor
        self.period_ns = period_ns
        self._measured_pub, self._truth_pub, self.truth_readers, self._clock_pub = publishers
        self.stats = stats
        self.max_samples = max_samples
        self._on_finish = on_finish
        self._truth_codec = cdr.LabelledArrayCodec(names.GROUND_TRUTH_FIELDS)
        self.set_joint(joint_name)
        self.state: PlantState = plant.state()
        self.command = 0.0             # the command the valve holds (V)
        self.k = 0                     # index of the last published sample
        self.origin_ns = 0             # stamp of sample 0
        self.awaiting = False          # the last published sample has no answer yet
        self.published_ns = 0          # monotonic instant of the last publication
        self.clock_every = 1           # lock-step: /clock before every this many samples
        self.finished = False
        self._measured_bytes = b""     # the last sample published on measured_joint_states, serialized

    def set_joint(self, joint_name: str) -> None:
        self._measured_codec = cdr.JointStateCodec([joint_name], ("position",))

    @property
    def stamp_ns(self) -> int:
        """Stamp of sample :attr:`k`."""
        return self.origin_ns + self.k * self.period_ns

    def advance(self, command: float, delay: float) -> None:
        """Integrate the current sample with ``command`` switched ``delay`` s into it."""
        self.state = self.plant.step(command, delay)
        self.command = command

    def hold(self, command: float) -> None:
        """``command`` acts from the start of the next sample (a second command within one)."""
        self.command = command
        self.plant.hold(command)
        self.state = self.plant.state()

    def publish(self) -> None:
        """Sample :attr:`k`: /clock (lock-step, when due), the reading, the ground truth if read."""
        if self.max_samples is not None and self.k >= self.max_samples:
            self.finish()
            return
        sec, nanosec = divmod(self.stamp_ns, 1_000_000_000)
        s = self.state
        if self._clock_pub is not None and self.k % self.clock_every == 0:
            self._clock_pub.publish(cdr.encode_clock(sec, nanosec))
        y = self.sensor.read(s.angle)
        data = self._measured_bytes = self._measured_codec.pack(sec, nanosec, "", (y,))
        self.awaiting = True
        self.published_ns = time.monotonic_ns()
        self._measured_pub.publish(data)
        if self.truth_readers:                              # off the critical path, and only if read
            self._truth_pub.publish(self._truth_codec.pack((
                sec, nanosec, s.angle, s.velocity, s.acceleration, s.pressure_1, s.pressure_2,
                s.load_torque, s.spool_position, s.applied_command, y)))
        self.stats.samples += 1

    def resend(self) -> None:
        """The last sample again, the same bytes (lock-step, before the loop answered sample 0)."""
        self.published_ns = time.monotonic_ns()
        self._measured_pub.publish(self._measured_bytes)

    def finish(self) -> None:
        self.awaiting = False
        if not self.finished:
            self.finished = True
            self._on_finish(self.k)
