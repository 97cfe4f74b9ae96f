"""The guards of the plant's valve input: the command watchdog on its own thread, one writer per valve.

Asserted on what the pure core's plant integrated (command and switch instant of every sample,
recorded by wrapping :meth:`PlantStep.advance`) and on the plant's /diagnostics status.
"""
from __future__ import annotations

import math
import time

import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.parameter import Parameter
from std_msgs.msg import Float64

from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.controller_node import ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.plant_node import PlantSimulator
from circhyd_ros.ros.valve_guard import CommandWatchdogThread, WriterGuard

QUIET = [Parameter("diagnostics_period", value=0.0)]


def _record_samples(plant: PlantSimulator) -> list[tuple[int, float, float]]:
    """(monotonic start of the sample, command, switch delay s) of every sample the pure core's
    plant integrates (sample k, at core time k T, starts at tick 1's instant + (k - 1) T)."""
    samples: list[tuple[int, float, float]] = []
    core, period = plant._plant, plant.step.period_ns
    step = core.step

    def spy(command: float, delay: float):
        k = round(core.time * 1e9 / period)
        samples.append((plant.scheduler.tick_1_ns + (k - 1) * period, command, delay))
        return step(command, delay)
    core.step = spy
    return samples


def _block(ros, seconds: float, how: str, note: dict, plant_state) -> None:
    """Stall the executor thread once, from a callback, for ``seconds`` (sleeping or busy), at a
    moment the plant's command watchdog is ok (a loaded machine can trip it before)."""
    def block() -> None:
        if plant_state() != "ok":
            return
        timer.cancel()
        note["start_ns"] = time.monotonic_ns()
        end = time.monotonic() + seconds
        if how == "sleep":
            time.sleep(seconds)
        else:
            while time.monotonic() < end:        # holds the GIL but for the interpreter's switches
                pass
        note["end_ns"] = time.monotonic_ns()
    timer = ros.probe.create_timer(0.001, block)


@pytest.mark.parametrize("how", ["sleep", "busy"])
def test_watchdog_thread_nulls_the_valve_while_the_executor_is_stalled(ros, how):
    """A 0.8 s stall of the executor thread (a callback that blocks): the valve is at null from
    command_timeout after the last command on, in the samples the plant catches up afterwards,
    instead of the last command held for the whole stall."""
    timeout = 0.05                 # not tripped before the stall by a loaded machine's late commands
    plant = ros.add(PlantSimulator, parameter_overrides=QUIET + [Parameter("command_timeout", value=timeout)])
    pub = ros.probe.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS)
    ros.probe.create_timer(0.001, lambda: pub.publish(Float64(data=2.0)))      # a controller at 2 V
    samples = _record_samples(plant)
    for _attempt in range(3):
        # A loaded machine can delay a command past the timeout just before the stall: the valve is then
        # at null from the stall's start (the watchdog resuming), and the trip cannot be timed. Again.
        assert ros.spin_until(lambda: plant.command_watchdog.state == "ok" and plant.sample_index > 200, 10.0)
        ros.spin_for(0.02)
        samples.clear()
        note: dict = {}
        _block(ros, 0.8, how, note, lambda: plant.command_watchdog.state)
        assert ros.spin_until(lambda: "end_ns" in note, 5.0)
        trip_ns = plant.scheduler.guard.nulled_at_ns          # the trip, before the catch-up
        last_ns = plant.command_watchdog.last_input_ns
        ros.spin_for(0.05)
        stalled = [(s, u, d) for s, u, d in samples if note["start_ns"] <= s < note["end_ns"] - 2_000_000]
        if stalled and stalled[0][1] == 2.0:
            break
    assert stalled and stalled[0][1] == 2.0, "the valve obeyed the 2 V commands when the stall began"
    assert plant.command_watchdog.trips >= 1
    assert len(stalled) > 700 and plant.stats.paused == 0, "the stall's samples were caught up"
    # where the valve went to null: the first sample that switches to 0 V before its end
    first = next(i for i, (_, u, d) in enumerate(stalled) if u == 0.0 and d < 1e-3)
    null_ns = stalled[first][0] + round(stalled[first][2] * 1e9)
    assert all(u == 0.0 and d == 0.0 for _, u, d in stalled[first + 1:]), \
        ("null until the commands came back", [x for x in stalled[first + 1:] if x[1:] != (0.0, 0.0)][:5],
         note, stalled[first])
    assert all(u == 2.0 or d == 1e-3 for _, u, d in stalled[:first]), "the held command before the trip"
    # the trip comes at command_timeout after the last command the stalled executor delivered
    # (plus the thread's wake-up: the interpreter switches threads every 5 ms under a busy callback)
    held = (null_ns - note["start_ns"]) * 1e-9
    print(f"stall at {note['start_ns']}: last command {(last_ns - note['start_ns']) * 1e-6:.3f} ms, trip "
          f"{(trip_ns - note['start_ns']) * 1e-6:.3f} ms, null {held * 1e3:.3f} ms")
    slack = 0.005 if how == "sleep" else 0.015
    assert held <= timeout + slack, f"valve held the last command {held * 1e3:.1f} ms into the stall"
    assert trip_ns is not None and abs(trip_ns - null_ns) <= 1_000


def test_watchdog_thread_check_trips_at_the_deadline_and_null_delay_places_it():
    now = [0]
    guard = CommandWatchdogThread(0.01, now_ns=lambda: now[0])
    guard.feed(1_000_000)
    now[0] = 5_000_000
    assert guard.check() == pytest.approx(2.5e-3) and not guard.tripped   # a quarter of the timeout
    now[0] = 9_000_000
    assert guard.check() == pytest.approx(2.000001e-3)                    # the deadline: 11 ms
    now[0] = 11_000_001
    guard.check()
    assert guard.tripped and guard.nulled_at_ns == 11_000_001 and guard.take_trip() and not guard.take_trip()
    assert guard.null_delay(10_000_000, 1_000_000) is None       # that sample ended before the trip
    assert guard.null_delay(10_500_000, 1_000_000) == pytest.approx(0.500001e-3)
    assert guard.null_delay(12_000_000, 1_000_000) == 0.0
    assert guard.feed(12_000_000) and guard.null_delay(12_000_000, 1_000_000) is None


def test_writer_guard_needs_a_second_writer_that_writes():
    now = [0]
    guard = WriterGuard(silent_time=0.5, now_ns=lambda: now[0])
    guard.matched(1)
    assert not guard.extra_command(1.0) and not guard.check()      # one writer: an extra is lateness
    guard.matched(2)
    assert not guard.extra_command(0.0) and not guard.check()      # a null command is no evidence
    guard.matched(1)
    guard.matched(2)
    assert not guard.check()                                    # matched but silent: no conflict
    assert guard.extra_command(1.0) and guard.check() and guard.conflicts == 1
    now[0] = 400_000_000
    assert not guard.extra_command(1.0) and guard.conflicts == 1   # prolonged, not a new one
    now[0] = 800_000_000
    assert guard.check()
    now[0] = 901_000_000
    assert not guard.check()                                    # silent for 0.5 s: over
    guard.extra_command(1.0)
    guard.matched(1)
    assert not guard.check()
    guard.matched(2)
    now[0] = 1_000_000_000
    guard.late_sample()
    assert not guard.extra_command(1.0) and not guard.check()     # the answer after a late one
    assert guard.extra_command(1.0) and guard.check()             # one more: a second writer
    now[0] = 2_000_000_000
    guard.late_sample()
    now[0] = 2_021_000_000
    assert guard.extra_command(1.0)                               # that late one is too old to explain it


def test_a_writer_matched_after_silence_makes_the_earlier_ones_stale_until_they_unmatch():
    now = [0]
    guard = WriterGuard(silent_time=0.5, now_ns=lambda: now[0])
    guard.matched(1)
    guard.command()
    now[0] = 100_000_000
    guard.command()
    now[0] = 101_000_000
    guard.matched(2)                         # a second writer while the first writes: both count
    assert guard.active == 2 and guard.extra_command(1.0) and guard.check()
    guard.matched(1)
    now[0] = 400_000_000                     # the writer killed at 0.1 s; its successor matched at 0.4 s,
    guard.matched(2)                         # sooner than the conflict's silent time: still a successor
    assert guard.stale == 1 and guard.active == 1
    guard.command()
    assert not guard.extra_command(1.0) and not guard.check()     # its own extra: no conflict
    now[0] = 450_000_000
    guard.matched(3)                         # a third one beside a writing successor: a conflict again
    assert guard.stale == 1 and guard.active == 2 and guard.extra_command(1.0)
    guard.matched(2)
    guard.matched(1)                         # the dead one's lease expired
    assert guard.stale == 0 and guard.writers == 1


def _loop(ros, **plant_params):
    params = QUIET + [Parameter(k, value=v) for k, v in plant_params.items()]
    plant = ros.add(PlantSimulator, parameter_overrides=params)
    ros.add(AngleFilter, parameter_overrides=QUIET)
    ros.add(ControllerNode, parameter_overrides=QUIET)
    assert ros.spin_until(lambda: plant.stats.answers > 500, 20.0)
    return plant


@pytest.mark.parametrize("policy", ["null", "report"])
def test_rogue_writer_at_10_v_2_khz_beside_the_controller(ros, policy):
    """A rogue valve_command writer (+10 V at 2 kHz) beside the controller: ERROR on /diagnostics;
    with the default policy the valve goes to null (the joint holds) instead of following it, and
    control comes back once the rogue is gone."""
    plant = _loop(ros, multiple_writers_policy=policy)
    samples = _record_samples(plant)
    angle_before = plant._state.angle
    rogue = ros.node("rogue")
    pub = rogue.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS)
    timer = rogue.create_timer(0.0005, lambda: pub.publish(Float64(data=10.0)))
    assert ros.spin_until(lambda: plant.writers.conflicts >= 1, 10.0)
    ros.spin_for(1.0)
    status = plant.health.status()
    assert status.level == DiagnosticStatus.ERROR and "writers drive the valve" in status.message
    assert plant.writers.writers == 2 and plant.health.events["writer_conflicts"] >= 1
    tens = sum(1 for _, u, _ in samples if u == 10.0)
    if policy == "report":
        # obeyed, none replaced by 0 V: each sample takes the latest command, the rogue's 10 V or the
        # controller's answer fighting it (which one wins a sample is the race of the two writers)
        assert plant.health.rejected["multiple_writers"] == 0 and tens >= 1
        assert sum(1 for _, u, _ in samples if u == 0.0) < 10
        return
    # at most the samples before the evidence (more under load: extras after late samples)
    assert tens <= 10, f"{tens} samples at the rogue's 10 V"
    assert plant.health.rejected["multiple_writers"] > 500                    # of about 3000
    assert abs(plant._state.angle - angle_before) < math.radians(3.0)
    assert samples[-1][1] == 0.0
    # the rogue leaves: the controller has the valve again (after command_resume_samples)
    rogue.destroy_timer(timer)
    ros.spin_for(0.1)                                             # a tick already queued runs first
    rogue.destroy_publisher(pub)
    assert ros.spin_until(lambda: plant.writers.writers == 1, 10.0)
    mark = len(samples)
    assert ros.spin_until(lambda: any(u != 0.0 for _, u, _ in samples[mark:]), 5.0)
    assert not plant.writers.check()
