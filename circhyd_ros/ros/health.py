"""Fault handling shared by the three nodes: counters, throttled warnings, watchdogs, stamp checks, /diagnostics.

* :class:`ThrottledLog`: at most one line per kind of fault and ``interval`` seconds (steady
  clock); the next line says how many were not logged in between.  Never one line per sample.
* :class:`Watchdog`: trips when no valid input was seen for ``timeout`` of its time base (the
  steady clock in real time, the node's sim time under ``use_sim_time``), counts trips and
  resumes.  It arms on the first valid input: before that the node is ``waiting`` (its output is
  null anyway).  A check that comes more than ``timeout`` after the node last ran (its previous
  check or its last input) means the checking node itself stalled (its queue may hold the
  input): the input gets one more check before the watchdog trips.
* :class:`StampSequence`: classifies each stamp against the last accepted one, in sample periods
  (``next``, ``gap`` of up to ``max_missed`` missed samples, ``jump`` beyond, ``repeat``,
  ``backwards``, ``restart`` after more than ``max_missed`` consecutive backwards stamps).
* :class:`LastExchange`: the last input a node answered and its answer, serialized: a
  byte-identical re-send of that input (the lock-step plant re-sends sample 0 until the loop
  answers it) gets the same answer again and changes nothing.
* :class:`NodeHealth`: the counters of one node (rejected inputs by reason, events, inputs
  handled, missed deadlines) and its ``diagnostic_msgs/DiagnosticArray`` on the absolute topic
  ``/diagnostics`` (the ROS convention, so that aggregators see every node), one status named
  ``"<fully qualified node name>: loop"`` per report, due on a steady-clock timer.  A report
  takes far longer than a sample's work (the plant's: its loop statistics, about thirty
  key/values), so it goes out in the loop's slack: when the timer finds the node in its loop
  (an input handled within the last sample period) the report waits for the end of the next
  input's handling, after the node's output, instead of delaying a tick or an answer; a node
  with no input, or a report already deferred for a whole period, reports at the timer.
"""
from __future__ import annotations

import json
import math
import time
from typing import Callable, Iterable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

from . import interfaces as names
from .cdr import JointStateView

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR"}

#: Seconds between two log lines about the same kind of fault.
WARNING_INTERVAL = 1.0
#: Missed deadlines above this fraction of the inputs handled in a report period make it WARN.
MISSED_DEADLINE_WARN_FRACTION = 0.01
#: diagnostic_msgs hardware_id of every status.
HARDWARE_ID = "circhyd_ros simulated hip actuator"


def steady_ns() -> int:
    """Steady (monotonic) clock in nanoseconds."""
    return time.monotonic_ns()


def steady_clock() -> Clock:
    """An rclpy steady clock, for timers that must not follow sim time or wall-clock jumps."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def status_name(node: Node) -> str:
    """The DiagnosticStatus name of a node's report: ``"<fully qualified name>: loop"``."""
    return f"{node.get_fully_qualified_name()}: loop"


class ThrottledLog:
    """Log lines throttled per key (see the module docstring)."""

    def __init__(self, logger, interval: float = WARNING_INTERVAL, clock: Callable[[], int] = steady_ns):
        self._logger = logger
        self._interval_ns = int(interval * 1e9)
        self._clock = clock
        self._last: dict[str, int] = {}
        self._suppressed: dict[str, int] = {}
        self.lines = 0

    def _emit(self, level: str, key: str, text: str) -> bool:
        now = self._clock()
        last = self._last.get(key)
        if last is not None and now - last < self._interval_ns:
            self._suppressed[key] = self._suppressed.get(key, 0) + 1
            return False
        self._last[key] = now
        hidden = self._suppressed.pop(key, 0)
        if hidden:
            text += f" ({hidden} more not logged since the last such line)"
        # One call site per severity: rclpy keys a logging call site's severity to its line.
        if level == "error":
            self._logger.error(text)
        elif level == "warning":
            self._logger.warning(text)
        else:
            self._logger.info(text)
        self.lines += 1
        return True

    def warning(self, key: str, text: str) -> bool:
        return self._emit("warning", key, text)

    def error(self, key: str, text: str) -> bool:
        return self._emit("error", key, text)

    def info(self, key: str, text: str) -> bool:
        return self._emit("info", key, text)


class Watchdog:
    """Input watchdog on an injectable time base (see the module docstring)."""

    WAITING, OK, TRIPPED = "waiting", "ok", "tripped"

    def __init__(self, timeout: float, now_ns: Callable[[], int] = steady_ns):
        self.timeout_ns = int(round(timeout * 1e9))
        self.now_ns = now_ns
        self.state = self.WAITING
        self.trips = 0
        self.resumes = 0
        self.checks = 0
        self.last_input_ns: int | None = None
        self._last_check_ns: int | None = None
        self._stalled = False

    @property
    def tripped(self) -> bool:
        return self.state == self.TRIPPED

    def set_timeout(self, timeout: float) -> None:
        self.timeout_ns = int(round(timeout * 1e9))

    def feed(self, now: int | None = None) -> bool:
        """A valid input arrived; True if this ends a trip (the node resumes)."""
        self.last_input_ns = self.now_ns() if now is None else now
        resumed = self.state == self.TRIPPED
        if resumed:
            self.resumes += 1
        self.state = self.OK
        return resumed

    def age_ns(self, now: int | None = None) -> int | None:
        """Time since the last valid input (None before the first)."""
        if self.last_input_ns is None:
            return None
        return (self.now_ns() if now is None else now) - self.last_input_ns

    def check(self, now: int | None = None) -> bool:
        """Evaluate the timeout; True if the watchdog trips at this check."""
        now = self.now_ns() if now is None else now
        previous, self._last_check_ns = self._last_check_ns, now
        self.checks += 1
        if self.state != self.OK:
            return False
        if previous is None or previous < self.last_input_ns:
            previous = self.last_input_ns                # an input proves the node ran then
        if now - previous > self.timeout_ns and not self._stalled:
            self._stalled = True           # this node stalled itself: one more check for the input
            return False
        self._stalled = False
        if now - self.last_input_ns > self.timeout_ns:
            self.state = self.TRIPPED
            self.trips += 1
            return True
        return False

    def reset(self) -> None:
        """Back to waiting for a first input (the counters stay)."""
        self.state = self.WAITING
        self.last_input_ns = None
        self._stalled = False


class StampSequence:
    """Stamps of an input stream against the sample grid (see the module docstring).

    :meth:`classify` returns ``(verdict, missed)``; ``missed`` is the number of missed samples of
    a ``gap``.  Accepting verdicts (``first``, ``next``, ``gap``, ``jump``, ``restart``) make the
    stamp the last accepted one; ``repeat`` and ``backwards`` leave it.
    """

    ACCEPTED = frozenset({"first", "next", "gap", "jump", "restart"})

    def __init__(self, period_ns: int, max_missed: int):
        self.period_ns = int(period_ns)
        self.max_missed = int(max_missed)
        self.last_ns: int | None = None
        self._backwards_run = 0

    def reset(self) -> None:
        self.last_ns = None
        self._backwards_run = 0

    def classify(self, stamp_ns: int) -> tuple[str, int]:
        if self.last_ns is None:
            verdict, missed = "first", 0
        else:
            steps = round((stamp_ns - self.last_ns) / self.period_ns)
            if steps == 0:
                return "repeat", 0
            if steps < 0:
                self._backwards_run += 1
                if self._backwards_run <= self.max_missed:
                    return "backwards", 0
                verdict, missed = "restart", 0
            elif steps == 1:
                verdict, missed = "next", 0
            elif steps - 1 <= self.max_missed:
                verdict, missed = "gap", steps - 1
            else:
                verdict, missed = "jump", steps - 1
        self.last_ns = stamp_ns
        self._backwards_run = 0
        return verdict, missed


class LastExchange:
    """The last input a node answered and its answer, both serialized (see the module docstring).

    Forgotten (:meth:`clear`) whenever what the answer depends on changes: a parameter change, a
    reset, an internal error.
    """

    __slots__ = ("_input", "_output")

    def __init__(self) -> None:
        self._input: bytes | None = None
        self._output: bytes | None = None

    def clear(self) -> None:
        self._input = self._output = None

    def remember(self, data: bytes, answer: bytes) -> None:
        self._input, self._output = data, answer

    def answered_again(self, data: bytes, publisher, health: "NodeHealth") -> bool:
        """If ``data`` is a re-send of the last input: its answer published again on ``publisher``
        and counted (``resends_answered``), True; else False and nothing done."""
        if self._input is None or data != self._input:
            return False
        publisher.publish(self._output)
        health.event("resends_answered")
        return True


def _format(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


class NodeHealth:
    """Counters and the /diagnostics report of one node.

    Parameters
    ----------
    node:
        The node; the report's publisher and timer are created on it.
    input_name:
        What the node reads (``valve_command``, ``measured_joint_states``, ``joint_states``),
        for log lines and messages.
    reasons:
        Kinds of rejected input, each counted as ``rejected.<reason>`` (listed even at 0).
    events:
        Other counted occurrences (``clamped``, ``samples_filled``...), listed even at 0.
    period:
        Seconds between two reports; 0 publishes none (the counters still count).
    sample_period:
        The loop's sample period (s): handling an input for longer is a missed deadline.
    watchdog:
        The node's input watchdog, if it has one (its state sets the level: tripped is ERROR).
    extra:
        Called at each report for node-specific key/values (a mapping).
    conditions:
        Called at each report for node-specific problems, (level, text) pairs (a stuck state).
    """

    def __init__(self, node: Node, *, input_name: str, reasons: Iterable[str], events: Iterable[str] = (),
                 period: float = 1.0, sample_period: float = 1.0e-3, watchdog: Watchdog | None = None,
                 extra: Callable[[], Mapping[str, object]] | None = None, warn_events: Iterable[str] = (),
                 conditions: Callable[[], Iterable[tuple[int, str]]] | None = None):
        self.node = node
        self.input_name = input_name
        self.rejected: dict[str, int] = dict.fromkeys(reasons, 0)
        self.events: dict[str, int] = dict.fromkeys(events, 0)
        self.warn_events = frozenset(warn_events)
        self.watchdog = watchdog
        self.extra = extra
        self.conditions = conditions
        self.log = ThrottledLog(node.get_logger())
        self.handled = 0
        self.missed_deadlines = 0
        self.max_handling_ns = 0
        self.deadline_ns = int(round(sample_period * 1e9))
        self.period = float(period)
        self.reports = 0
        self._last_report = self._snapshot()
        self._last_report_ns = steady_ns()
        self._last_input_ns: int | None = None       # end of the last input's handling
        self.report_pending = False                  # due, waiting for the end of the next input
        self.report_ns = 0                           # time spent in reports, in total
        self.longest_report_ns = 0
        self.name = status_name(node)
        self._pub = node.create_publisher(DiagnosticArray, names.DIAGNOSTICS, 10)
        self._timer = (node.create_timer(self.period, self.report_due, clock=steady_clock())
                       if self.period > 0.0 else None)

    def destroy(self) -> None:
        """Destroy the report's publisher and timer (the node lives on: a lifecycle cleanup)."""
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None
        self.node.destroy_publisher(self._pub)

    # -- counting --------------------------------------------------------------------------
    @property
    def dropped(self) -> int:
        """Rejected inputs, all reasons."""
        return sum(self.rejected.values())

    def reject(self, reason: str, detail: str, level: str = "warning") -> None:
        """Count a rejected input of kind ``reason`` and log it (throttled). Nothing once the
        node's context is down: what failed then is the middleware under a node shutting down
        (its publish), not the input."""
        if not self.node.context.ok():
            return
        self.rejected[reason] = self.rejected.get(reason, 0) + 1
        n = self.rejected[reason]
        getattr(self.log, level)(reason, f"{self.input_name}: {detail} [rejected.{reason}: {n} so far]")

    def event(self, name: str, count: int = 1, detail: str | None = None, level: str = "warning") -> None:
        """Count ``count`` occurrences of ``name``; log ``detail`` (throttled) if given."""
        self.events[name] = self.events.get(name, 0) + count
        if detail is not None:
            getattr(self.log, level)(name, f"{detail} [{name}: {self.events[name]} so far]")

    def begin(self) -> int:
        return time.monotonic_ns()

    def end(self, started_ns: int) -> None:
        """An input handled; a handling time beyond the sample period is a missed deadline.
        Publishes the report if it is due (see the module docstring)."""
        now = time.monotonic_ns()
        took = now - started_ns
        self.handled += 1
        self._last_input_ns = now
        if took > self.max_handling_ns:
            self.max_handling_ns = took
        if took > self.deadline_ns:
            self.missed_deadlines += 1
        if self.report_pending:
            self.report_pending = False
            self.publish()

    def report_due(self) -> None:
        """The report timer: publish now, or at the end of the next input if the loop runs."""
        last = self._last_input_ns
        in_loop = last is not None and steady_ns() - last <= self.deadline_ns
        if in_loop and not self.report_pending:
            self.report_pending = True
            return
        self.report_pending = False
        self.publish()

    def counters(self) -> dict[str, object]:
        """Every counter, flat (``rejected.<reason>``, events, watchdog), for logs and tests."""
        out: dict[str, object] = {"inputs": self.handled, "missed_deadlines": self.missed_deadlines,
                                  "rejected_total": self.dropped}
        out.update({f"rejected.{k}": v for k, v in self.rejected.items()})
        out.update(self.events)
        if self.watchdog is not None:
            out.update({"watchdog": self.watchdog.state, "watchdog_trips": self.watchdog.trips,
                        "watchdog_resumes": self.watchdog.resumes})
        return out

    def final_line(self) -> str:
        """One log line with every counter (logged by the nodes when they are destroyed)."""
        try:
            extra = dict(self.extra()) if self.extra is not None else {}
        except Exception:            # at shutdown the context may be gone (subscription counts)
            extra = {}
        return "final counters: " + json.dumps({**self.counters(), **extra}, default=str, sort_keys=True)

    # -- report ----------------------------------------------------------------------------
    def _snapshot(self) -> dict[str, int]:
        return {"handled": self.handled, "missed": self.missed_deadlines,
                **{f"r.{k}": v for k, v in self.rejected.items()},
                **{f"e.{k}": v for k, v in self.events.items() if k in self.warn_events}}

    def status(self, now_ns: int | None = None) -> DiagnosticStatus:
        """The node's DiagnosticStatus now; the level looks at what happened since the last report."""
        now_ns = steady_ns() if now_ns is None else now_ns
        snap = self._snapshot()
        last = self._last_report
        elapsed = max((now_ns - self._last_report_ns) * 1e-9, 1e-9)
        delta = {k: v - last.get(k, 0) for k, v in snap.items()}
        self._last_report, self._last_report_ns = snap, now_ns
        rate = delta["handled"] / elapsed
        level, problems = OK, []
        new_rejections = {k[2:]: v for k, v in delta.items() if k.startswith("r.") and v}
        new_events = {k[2:]: v for k, v in delta.items() if k.startswith("e.") and v}
        if new_rejections:
            level = WARN
            problems.append("rejected " + ", ".join(f"{k} x{v}" for k, v in sorted(new_rejections.items())))
        if new_events:
            level = WARN
            problems.append(", ".join(f"{k} x{v}" for k, v in sorted(new_events.items())))
        if delta["missed"] > MISSED_DEADLINE_WARN_FRACTION * max(delta["handled"], 1):
            level = WARN
            problems.append(f"{delta['missed']} missed deadlines")
        values: dict[str, object] = {"loop_rate_hz": rate, "inputs": self.handled,
                                     "missed_deadlines": self.missed_deadlines,
                                     "max_handling_us": self.max_handling_ns * 1e-3,
                                     "rejected_total": self.dropped}
        values.update({f"rejected.{k}": v for k, v in self.rejected.items()})
        values.update(self.events)
        wd = self.watchdog
        if wd is not None:
            age = wd.age_ns()
            values.update({"watchdog": wd.state, "watchdog_trips": wd.trips, "watchdog_resumes": wd.resumes,
                           "watchdog_timeout_s": wd.timeout_ns * 1e-9,
                           "input_age_s": age * 1e-9 if age is not None else float("nan")})
            if wd.state == Watchdog.TRIPPED:
                level = ERROR
                problems.insert(0, f"watchdog tripped: no valid {self.input_name} for "
                                   f"{(age or 0) * 1e-9:.3f} s, valve at null")
            elif wd.state == Watchdog.WAITING:
                level = max(level, WARN)
                problems.insert(0, f"waiting for {self.input_name}")
        if self.extra is not None:
            values.update(self.extra())
        for condition_level, problem in (self.conditions() if self.conditions is not None else ()):
            level = max(level, condition_level)
            problems.insert(0, problem)
        message = "; ".join(problems) if problems else "ok"
        return DiagnosticStatus(level=level, name=self.name, message=message, hardware_id=HARDWARE_ID,
                                values=[KeyValue(key=k, value=_format(v)) for k, v in values.items()])

    def publish(self) -> None:
        """Publish the report now (:attr:`report_ns` and :attr:`longest_report_ns` time it)."""
        started = steady_ns()
        array = DiagnosticArray(status=[self.status()])
        array.header.stamp = self.node.get_clock().now().to_msg()
        self.reports += 1
        self._pub.publish(array)
        took = steady_ns() - started
        self.report_ns += took
        self.longest_report_ns = max(self.longest_report_ns, took)


def accept_joint_state(msg: JointStateView, joint: str, fields: Sequence[str], label: str, health: NodeHealth,
                       stamps: StampSequence, need: str = "",
                       position_limits: tuple[float, float] | None = None,
                       screen: Callable[[list[float], int], tuple[str, str] | None] | None = None,
                       ) -> tuple[list[float], int, str, int] | None:
    """The checks of a (decoded) JointState input shared by the filter and the controller.

    ``joint`` must be named, the arrays must fit the names (``fields`` one value per name),
    the values of ``fields`` for ``joint`` finite, the stamp neither repeated nor backwards
    (:class:`StampSequence`), and the position within ``position_limits`` (min, max) if given;
    ``screen(values, stamp_ns)``, if given, returns (reason, detail) for a value or stamp the node
    rejects before the stamp sequence sees it.
    Returns (those values, stamp in ns, stamp verdict, samples
    missed), or None once the rejection is counted and logged (``label`` names the values in
    the log, ``need`` explains an array mismatch).
    """
    i = names.joint_index(msg.name, joint)
    if i is None:
        health.reject("joint_missing", f"no joint {joint!r} in {list(msg.name)[:8]!r}: dropped")
        return None
    mismatch = names.array_mismatch(msg, fields)
    if mismatch is not None:
        health.reject("arrays_mismatched", f"{mismatch}{need}: dropped")
        return None
    values = [float(getattr(msg, field)[i]) for field in fields]
    if not all(math.isfinite(v) for v in values):
        shown = repr(values[0]) if len(values) == 1 else f"({', '.join(map(repr, values))})"
        health.reject("non_finite", f"non-finite {label} {shown}: dropped")
        return None
    if position_limits is not None:
        low, high = position_limits
        position = float(msg.position[i])
        if not low <= position <= high:
            health.reject("out_of_range", f"position {position!r} rad outside [position_min, position_max] = "
                                          f"[{low:g}, {high:g}]: dropped")
            return None
    stamp_ns = msg.stamp_ns
    if screen is not None:
        rejection = screen(values, stamp_ns)
        if rejection is not None:
            health.reject(rejection[0], f"{rejection[1]}: dropped")
            return None
    last_ns = stamps.last_ns
    verdict, missed = stamps.classify(stamp_ns)
    if verdict == "repeat":
        health.reject("stamp_repeated", f"stamp {stamp_ns} ns repeats the last one: dropped")
        return None
    if verdict == "backwards":
        health.reject("stamp_backwards", f"stamp {stamp_ns} ns is {(last_ns - stamp_ns) * 1e-6:.3f} ms before "
                                         "the last accepted one: dropped")
        return None
    return values, stamp_ns, verdict, missed


def matched(endpoint) -> int:
    """``get_subscription_count()`` of a publisher (or ``get_publisher_count()`` of a subscription);
    -1 once the context is gone (the final counters are logged at shutdown)."""
    try:
        count = getattr(endpoint, "get_subscription_count", None) or endpoint.get_publisher_count
        return count()
    except Exception:
        return -1


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """A DiagnosticStatus's key/values as a dict."""
    return {kv.key: kv.value for kv in status.values}


class LogsFinalCounters:
    """Mixin for a Node whose ``health`` is a :class:`NodeHealth`: one ``final counters`` line
    in the log when the node is destroyed."""

    def destroy_node(self) -> None:
        if getattr(self, "health", None) is not None:
            self.get_logger().info(self.health.final_line())
        super().destroy_node()
