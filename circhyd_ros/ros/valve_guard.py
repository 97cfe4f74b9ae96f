"""What guards the simulated valve's input: the command watchdog on its own thread, one writer per valve.

Both are plain Python (no rclpy) so that they can be driven and tested without an executor;
the design and the protocol are in ``docs/protocol.md`` ("Command watchdog", "One writer").
"""
from __future__ import annotations

import threading
import time
from collections import deque
from typing import Callable

from .health import Watchdog, steady_ns

#: Seconds a second matched valve_command writer must stay silent (no command beyond one per
#: sample) before it is taken for a dead one still within its participant's lease.
SILENT_WRITER_TIME = 0.5
#: Seconds without any command after which every matched writer is taken for dead when another
#: one matches: a live controller writes every sample, and at least every half estimate_timeout
#: (capped at 0.05 s) when estimates stop, while a restarted process takes longer than this to
#: start and match (rclpy's import alone takes about 0.3 s).
DEAD_WRITER_TIME = 0.1
#: Most late samples whose answers may still come (the writer's and the plant's reader queues,
#: keep-last 10 each), and for how long (s): a command beyond one per sample within that time of
#: a late sample is taken for its late answer, not for a second writer.
MAX_LATE_CREDIT = 20
LATE_CREDIT_TIME = 0.02
#: Shortest wait of the watchdog thread between two checks (s).
MIN_CHECK_PERIOD = 0.2e-3


class CommandWatchdogThread:
    """The real-time command watchdog, checked on a thread of its own (not the executor's).

    It owns the :class:`~.health.Watchdog` and :attr:`lock`: the executor thread feeds it and
    asks :meth:`null_delay` under the lock, the thread checks it at least every quarter of the
    timeout and at each deadline. A trip records its instant (:attr:`nulled_at_ns`): every
    sample the plant integrates without its command from then on switches to null at that
    instant, so that a stalled executor (its ticks and catch-up late) cannot hold the last
    command beyond ``command_timeout``.
    """

    def __init__(self, timeout: float, now_ns: Callable[[], int] = steady_ns):
        self.watchdog = Watchdog(timeout, now_ns)
        self.lock = threading.Lock()
        self.nulled_at_ns: int | None = None      # instant of the current trip (None: not tripped)
        self._trip_logged = True                  # the current trip was reported by the executor
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    # -- executor thread ------------------------------------------------------------------
    @property
    def tripped(self) -> bool:
        return self.watchdog.tripped

    def feed(self, now: int) -> bool:
        """A valid command at ``now``; True if it ends a trip."""
        with self.lock:
            self.nulled_at_ns = None
            return self.watchdog.feed(now)

    def set_timeout(self, timeout: float) -> None:
        with self.lock:
            self.watchdog.set_timeout(timeout)

    def null_delay(self, sample_ns: int, period_ns: int) -> float | None:
        """For a sample starting at ``sample_ns`` run without its command: seconds into it at
        which the valve goes to null (0 if before), or None if the watchdog has not tripped by
        the sample's end."""
        with self.lock:
            at = self.nulled_at_ns
        if at is None or at >= sample_ns + period_ns:
            return None
        return max(at - sample_ns, 0) * 1e-9

    def take_trip(self) -> bool:
        """True once per trip: the executor logs it (logging stays off the watchdog thread)."""
        if self._trip_logged:
            return False
        self._trip_logged = True
        return True

    # -- the watchdog thread --------------------------------------------------------------
    def check(self, now: int | None = None) -> float:
        """One check; the seconds until the next one is due (up to a quarter of the timeout)."""
        with self.lock:
            wd = self.watchdog
            now = wd.now_ns() if now is None else now
            if wd.check(now):
                self.nulled_at_ns = now
                self._trip_logged = False
            quarter = wd.timeout_ns // 4
            wait = quarter
            if wd.state == Watchdog.OK:
                wait = min(quarter, wd.last_input_ns + wd.timeout_ns + 1 - now)
        return max(wait * 1e-9, MIN_CHECK_PERIOD)

    def start(self, name: str = "command_watchdog") -> None:
        """Start the thread (it inherits the caller's scheduling: SCHED_FIFO if the node has it)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=name, daemon=True)
            self._thread.start()

    def stop(self, timeout: float = 1.0) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout)
            self._thread = None

    def _run(self) -> None:
        wait = 0.0
        while not self._stop.wait(wait):
            wait = self.check()


class WriterGuard:
    """One writer per valve: whether commands come from more than one ``valve_command`` writer.

    The count of matched writers comes from the subscription's matched events; rclpy's message
    info carries no publisher GID, so a command cannot be traced to its writer. With more than
    one writer matched, a command beyond one per sample that no late sample explains (a late
    answer makes the next sample's answer come second; :meth:`late_sample` counts them, up to
    :data:`MAX_LATE_CREDIT` within :data:`LATE_CREDIT_TIME`) is the evidence that more than one writes: it begins a conflict,
    and every further command beyond one per sample prolongs it; it ends after
    :data:`SILENT_WRITER_TIME` s without one, or when the count drops to one. A matched writer
    that sends nothing (a killed one stays matched until its participant's lease expires, 20 s
    with Fast DDS defaults) makes no conflict; nor do its successor's extra commands (the
    answer after its own estimate watchdog's 0 V comes second): a writer matched after no command
    came for :data:`DEAD_WRITER_TIME` makes the ones matched before it ``stale`` (dead, within
    their lease) until the count drops by as many.  A stale writer that comes back to life (a
    stopped process continued) is not told from its successor: rclpy's message info carries no
    publisher GID, and the EventsExecutor gives no message info at all.
    """

    def __init__(self, silent_time: float = SILENT_WRITER_TIME, now_ns: Callable[[], int] = time.monotonic_ns,
                 dead_time: float = DEAD_WRITER_TIME):
        self.writers = 0
        self.stale = 0                     # matched writers taken for dead ones (see above)
        self.conflicts = 0                 # conflicts begun
        self._last_command_ns: int | None = None
        self._silent_ns = round(silent_time * 1e9)
        self._dead_ns = round(dead_time * 1e9)
        self._now_ns = now_ns
        self._evidence_ns: int | None = None   # the last command beyond one per sample, in a conflict
        self._late_ns: deque[int] = deque(maxlen=MAX_LATE_CREDIT)   # late samples, answers may come

    def late_sample(self, now: int | None = None) -> None:
        """A sample ran without its answer (which may come in the next one)."""
        self._late_ns.append(self._now_ns() if now is None else now)

    @property
    def active(self) -> int:
        """Matched writers not taken for dead ones."""
        return self.writers - self.stale

    def command(self, now: int | None = None) -> None:
        """A command (any) arrived."""
        self._last_command_ns = self._now_ns() if now is None else now

    def matched(self, count: int, now: int | None = None) -> None:
        """The subscription's matched writers changed to ``count``."""
        now = self._now_ns() if now is None else now
        last = self._last_command_ns
        if count > self.writers and last is not None and now - last > self._dead_ns:
            self.stale = self.writers          # all silent since before it: a successor of dead ones
        elif count < self.writers:
            self.stale = max(0, self.stale - (self.writers - count))
        self.writers = count
        if self.active <= 1:
            self._evidence_ns = None

    def extra_command(self, u: float, now: int | None = None) -> bool:
        """A command ``u`` beyond one per sample; True if it begins a conflict. A null command
        (the controller's own estimate watchdog sends them between answers) and the answer after
        a late sample are no evidence."""
        if self.active <= 1 or u == 0.0:
            return False
        now = self._now_ns() if now is None else now
        late = self._late_ns
        while late and now - late[0] > LATE_CREDIT_TIME * 1e9:
            late.popleft()
        if late:
            late.popleft()                     # the answer after a late one
            return False
        begins = not self.check(now)
        self._evidence_ns = now
        self.conflicts += begins
        return begins

    def check(self, now: int | None = None) -> bool:
        """Whether a conflict is on (it ends once the other writers stayed silent long enough)."""
        if self._evidence_ns is not None:
            now = self._now_ns() if now is None else now
            if now - self._evidence_ns > self._silent_ns:
                self._evidence_ns = None
        return self._evidence_ns is not None
