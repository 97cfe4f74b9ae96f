"""When the plant's samples run: the real-time and the lock-step schedulers over one :class:`~.plant_step.PlantStep`.

Both take a command the plant node has validated (:meth:`command`, then :meth:`answer` if it
answers the current sample) and run their own timers on the node's steady clock. The protocols
(the tick grid and the catch-up of missed ticks, the command watchdog thread, the lock-step
start, re-sends of sample 0 and ``lockstep_timeout``) are described in ``docs/protocol.md``.
"""
from __future__ import annotations

import time

from . import interfaces as names
from .plant_step import PlantStep
from .valve_guard import CommandWatchdogThread

#: Real time: the longest stall (s) whose skipped ticks are simulated; the physics pauses for the rest.
MAX_CATCH_UP = 1.0
#: Lock-step: until the loop has answered once, sample 0 goes out again after this many wall seconds
#: without an answer (a filter answers the re-sent bytes with its estimate again), instead of
#: timing out: the run starts at its first answer.
START_RESEND = 0.25
#: Lock-step autostart: wall seconds the plant waits, once its own links are up, for the graph to
#: show the filter -> controller link before it starts without it.
CHAIN_WAIT = 5.0
#: Lock-step autostart: consecutive checks (one per lock-step watchdog period, 50 ms by default)
#: that must see the whole loop: time for the filter's writer and the controller's reader, both
#: in the graph, to match each other too.
CHAIN_CHECKS = 2


class RealTimeScheduler:
    """Samples on a steady-clock timer at 1/sample_period; the command watchdog on its own thread."""

    lockstep = False

    def __init__(self, node, step: PlantStep):
        self.node = node
        self.step = step
        self.guard = CommandWatchdogThread(node._local.command_timeout)
        self.resume_streak = 0         # consecutive samples answered by a valid command while tripped
        self.timer = None
        self.tick_ns = 0               # monotonic instant of the last tick
        self.tick_1_ns = 0             # monotonic instant tick 1 (sample 1) is due, on the timer's grid
        self.sample_ns = 0             # monotonic instant of the current sample, on that grid

    @property
    def watchdog(self):
        return self.guard.watchdog

    def start(self, now: int) -> None:
        self.tick_ns = now
        self.timer = self.node.create_timer(self.node.sample_period, self.on_tick, clock=self.node.wall)
        self.tick_1_ns = time.monotonic_ns() + self.timer.time_until_next_call()
        self.sample_ns = self.tick_1_ns - self.step.period_ns
        self.guard.start()

    def stop(self) -> None:
        if self.timer is not None:
            self.timer.cancel()
        self.guard.stop()

    def set_timeouts(self, local) -> None:
        self.guard.set_timeout(local.command_timeout)

    # -- commands ---------------------------------------------------------------------------
    def command(self, u: float, valid: bool, now: int) -> float:
        """What the valve gets of a (made safe) command: null while the watchdog is tripped,
        until valid commands answered command_resume_samples consecutive samples."""
        if self.guard.tripped:
            if valid:
                return self._resuming(u, now)
            if self.step.awaiting:
                self.resume_streak = 0  # an invalid answer breaks a run of consecutive valid ones
            return 0.0
        if valid:
            self.guard.feed(now)
        return u

    def _resuming(self, u: float, now: int) -> float:
        health, local = self.node.health, self.node._local
        if self.step.awaiting:
            self.resume_streak += 1
        needed = local.command_resume_samples
        if self.resume_streak < needed:
            health.event("resume_pending", detail=(
                f"valid valve command while the watchdog is tripped: valve kept at null until commands answer "
                f"{needed} consecutive samples ({self.resume_streak} so far)"), level="info")
            return 0.0
        self.resume_streak = 0
        self.guard.feed(now)
        health.log.info("watchdog_resume", f"valve commands are back for {needed} consecutive samples: "
                                           f"watchdog cleared ({self.watchdog.trips} trip(s) so far)")
        return u

    def answer(self, u: float, now: int) -> None:
        """Integrate the sample now that its input is known (the valve switched at its arrival, or
        earlier at a watchdog trip within the sample); the next tick only publishes."""
        delay = min(max((now - self.sample_ns) * 1e-9, 0.0), self.node.sample_period)
        null_delay = self.guard.null_delay(self.sample_ns, self.step.period_ns)
        if null_delay is not None:
            delay = min(delay, null_delay)
        self.step.advance(u, delay)

    # -- ticks ------------------------------------------------------------------------------
    def _due_sample(self, now: int) -> int:
        """The index of this tick's sample on the timer's grid. The instant of the timer's next
        call is exact (rcl keeps it on the grid, skipping missed periods); ``now``, the
        callback's, is late by the wake-up."""
        until = self.timer.time_until_next_call() if self.timer is not None else None
        if until is None:
            return self.step.k + 1
        return round((now + until - self.tick_1_ns) / self.step.period_ns)

    def _run_held(self, sample_ns: int) -> None:
        """Integrate the sample starting at ``sample_ns`` without its command: the held one, to
        null from the watchdog's trip if it tripped."""
        step = self.step
        null_delay = self.guard.null_delay(sample_ns, step.period_ns)
        if null_delay is None:
            step.advance(step.command, 0.0)
        else:
            step.advance(0.0, null_delay)

    def on_tick(self) -> None:
        node, step, stats = self.node, self.step, self.step.stats
        now = time.monotonic_ns()
        due = self._due_sample(now)
        node._apply_changes()
        period = now - self.tick_ns
        stats.period_ns.append(period)
        if period > 1.5 * step.period_ns:
            stats.overruns += 1
            node.health.event("tick_overruns")
        self.tick_ns = now
        if self.guard.take_trip():
            node.health.log.error("watchdog", f"no valid valve command for {node._local.command_timeout:g} s: "
                                              "valve at null until commands return "
                                              f"({self.watchdog.trips} trip(s) so far)")
        if step.awaiting:            # no answer: the sample runs with the last command
            self.resume_streak = 0
            stats.late += 1
            node.health.missed_deadlines += 1
            node.writers.late_sample()
            self._run_held(self.sample_ns)
        skipped = max(due - step.k - 1, 0)          # ticks the timer skipped: the process stalled
        if step.max_samples is not None:
            skipped = min(skipped, max(step.max_samples - step.k - 1, 0))
        if skipped:
            self._catch_up(skipped)
        step.k += 1
        self.sample_ns = self.tick_1_ns + (step.k - 1) * step.period_ns
        step.publish()

    def _catch_up(self, skipped: int) -> None:
        """Simulate the samples of ``skipped`` ticks the process missed, with the command held (to
        null from a watchdog trip), and count them; they are never published."""
        step = self.step
        simulated = min(skipped, round(MAX_CATCH_UP / self.node.sample_period))
        for j in range(simulated):
            self._run_held(self.tick_1_ns + (step.k + j) * step.period_ns)
        step.k += skipped
        step.stats.skipped += skipped
        step.stats.paused += skipped - simulated
        self.node.health.event("samples_skipped", skipped, detail=(
            f"{skipped} tick(s) missed (the process stalled for {skipped * self.node.sample_period * 1e3:.0f} ms "
            "or more): their samples simulated with the command held, not published"
            + ("" if simulated == skipped else f"; the physics paused for the {skipped - simulated} beyond "
               f"{MAX_CATCH_UP:g} s")))


class LockStepScheduler:
    """Sample k+1 only once the command answering k has come (or ``lockstep_timeout``)."""

    lockstep = True
    watchdog = None

    def __init__(self, node, step: PlantStep):
        self.node = node
        self.step = step
        self.timer = None              # starts the loop and checks lockstep_timeout
        self.sample_0_ns = 0           # monotonic instant of sample 0's first publication
        self.settle_until_ns = 0       # after re-sends of sample 0: sample 1 waits until then
        self._links_up_ns: int | None = None   # autostart: since when the plant's own links are up
        self._chain_seen = 0                    # autostart: consecutive checks seeing the whole loop
        self.start_timer()

    def start(self, now: int) -> None:
        self.sample_0_ns = now

    def stop(self) -> None:
        pass

    def set_timeouts(self, local) -> None:
        if self.timer is not None and local.lockstep_timeout != self._timeout:
            self.start_timer()

    def start_timer(self) -> None:
        """(Re)start the timer that starts the loop and checks lockstep_timeout (at a quarter of
        it, at most every 50 ms)."""
        if self.timer is not None:
            self.node.destroy_timer(self.timer)
        self._timeout = self.node._local.lockstep_timeout
        self.timer = self.node.create_timer(min(0.05, self._timeout / 4.0), self.on_timer, clock=self.node.wall)

    def command(self, u: float, valid: bool, now: int) -> float:
        return u

    def answer(self, u: float, now: int) -> None:
        step = self.step
        step.advance(u, self.node._timing.computation_delay)
        if step.k == 0 and self.node.health.events["start_resends"]:
            # Answers to the copies of sample 0 may still come: sample 1 waits for them (they
            # are then counted as commands beyond one per sample, not taken as its answer).
            self.settle_until_ns = now + round(START_RESEND * 1e9)
        else:
            step.k += 1
            step.publish()

    def on_timer(self) -> None:
        node, step = self.node, self.step
        if not node.started:
            if node.autostart and self.ready_to_start():
                node.start()
            return
        node._apply_changes()         # a plant waiting for a command is between two samples
        if self.settle_until_ns:
            if time.monotonic_ns() >= self.settle_until_ns:
                self.settle_until_ns = 0
                step.k += 1
                step.publish()
            return
        if step.awaiting and not step.finished:
            waited = (time.monotonic_ns() - step.published_ns) * 1e-9
            timeout = node._local.lockstep_timeout
            if step.stats.answers == 0 and step.k == 0:
                if waited >= START_RESEND:
                    self._resend_sample_0()
            elif waited > timeout:
                step.stats.timeouts += 1
                node.health.event("lockstep_timeouts", detail=(
                    f"lock-step: no command for sample {step.k} within {timeout:g} s; "
                    "proceeding with the valve at null. Should that command still come, it is taken as the "
                    "answer to a later sample (valve_command carries no stamp): the run then lags one sample "
                    "and no longer reproduces the pure core"), level="error")
                step.awaiting = False
                step.advance(0.0, node._timing.computation_delay)
                step.k += 1
                step.publish()

    def _resend_sample_0(self) -> None:
        """Before the first answer: sample 0 again, the same bytes. A late joiner of the loop (a
        controller whose reader had not matched the filter's writer yet) then still gets it."""
        node = self.node
        waited = (time.monotonic_ns() - self.sample_0_ns) * 1e-9
        if waited <= node._local.lockstep_timeout:
            level, why = "info", "filter and controller not matched yet?"
        else:             # by now a mismatch is unlikely: the filter or the controller drops it?
            level, why = "warning", ("see the filter's and the controller's rejected.* counters on /diagnostics "
                                     "(joint_name, position limits)")
        node.health.event("start_resends", detail=(
            f"lock-step: no answer to sample 0 for {waited:.2f} s ({why}): sample 0 sent again, every "
            f"{START_RESEND:g} s until the loop answers; lockstep_timeout counts from the first answer on"),
            level=level)
        self.step.resend()

    # -- autostart ------------------------------------------------------------------------
    def ready_to_start(self) -> bool:
        """The loop is up, or the plant's own links have been up for CHAIN_WAIT s without the
        graph showing the rest of it."""
        node = self.node
        if not node.connected():
            self._links_up_ns, self._chain_seen = None, 0
            return False
        now = time.monotonic_ns()
        if self._links_up_ns is None:
            self._links_up_ns = now
        if node.loop_visible():
            self._chain_seen += 1
            if self._chain_seen >= CHAIN_CHECKS:
                node.get_logger().info("lock-step: filter and controller connected (the loop is up), starting at t = 0")
                return True
            return False
        self._chain_seen = 0
        if now - self._links_up_ns >= CHAIN_WAIT * 1e9:
            node.get_logger().warning(
                f"lock-step: a filter reads {names.MEASURED_JOINT_STATES} and a controller writes "
                f"{names.VALVE_COMMAND}, but after {CHAIN_WAIT:g} s the graph still shows no node passing "
                f"{node.resolve_topic_name(names.JOINT_STATES)} from one to the other (remapped on those nodes "
                "only?): starting anyway (sample 0 goes out again until the loop answers it)")
            return True
        return False
