"""Bad input, watchdogs and diagnostics, node by node, with the message handlers called directly.

The nodes live in a private Context; their output publishers are replaced by recorders, so no
spinning is needed and nothing depends on timing (the watchdogs get a fake clock).  Hypothesis
feeds arbitrary JointState / Float64 contents and arbitrary parameter values; whatever comes in,
no exception escapes a handler, nothing non-finite is published and every command is within the
valve limit.
"""
from __future__ import annotations

import dataclasses
import math
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rclpy.context import Context
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from circhyd_ros.core.control.pid import Pid
from circhyd_ros.core.differentiators import TrackingFilter
from circhyd_ros.core.params import FilterParameters, PlantParameters
from circhyd_ros.ros import interfaces as names
from circhyd_ros.ros.controller_node import STUCK_SAMPLES, ControllerNode
from circhyd_ros.ros.filter_node import AngleFilter
from circhyd_ros.ros.health import StampSequence, ThrottledLog, Watchdog, status_values
from circhyd_ros.ros.node_params import DEFAULT_JOINT_NAME, ControllerNodeParameters
from circhyd_ros.ros import plant_schedulers
from circhyd_ros.ros.plant_node import PlantSimulator
from circhyd_ros.ros.plant_step import LoopStatistics, SampleWindow

JOINT = DEFAULT_JOINT_NAME
MS = 1_000_000
LIMIT = PlantParameters().valve_limit
TIMEOUT_NS = int(ControllerNodeParameters().estimate_timeout * 1e9)


def wire(msg) -> bytes:
    """A message as the nodes' raw subscriptions receive it: serialized by rclpy."""
    return serialize_message(msg)


class Capture:
    """Stands in for a Publisher: keeps what is published, decoded by rclpy (not by circhyd_ros.ros.cdr)."""

    def __init__(self, msg_type=JointState):
        self.msg_type = msg_type
        self.got: list = []

    def publish(self, data: bytes) -> None:
        msg = deserialize_message(data, self.msg_type)
        if isinstance(msg, Float64):
            self.got.append(msg.data)
        else:
            self.got.append((tuple(msg.position), tuple(msg.velocity), tuple(msg.effort)))

    def get_subscription_count(self) -> int:
        return 0


class FakeClock:
    def __init__(self, ns: int = 1_000_000_000):
        self.ns = ns

    def __call__(self) -> int:
        return self.ns


def reading(k: int | None, y: float = 0.0, name: str = JOINT) -> JointState:
    msg = JointState(name=[name], position=[y])
    if k is not None:
        msg.header.stamp = names.ns_to_stamp(k * MS)
    return msg


def estimate(k: int, x1: float = 0.0, x2: float = 0.0, x3: float = 0.0) -> JointState:
    msg = JointState(name=[JOINT], position=[x1], velocity=[x2], effort=[x3])
    msg.header.stamp = names.ns_to_stamp(k * MS)
    return msg


def make_filter(ros, **params) -> AngleFilter:
    node = ros.add(AngleFilter, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    node._pub = Capture()
    return node


def follow_stamps(node: ControllerNode) -> None:
    """The node's clock reads its last accepted stamp: these tests stamp estimates from 0 (1970),
    not at the ROS time of day the stamp-plausibility check compares with (tested on its own)."""
    node.clock_ns = lambda: node._stamps.last_ns or 0


def make_controller(ros, clock: FakeClock | None = None, **params) -> ControllerNode:
    node = ros.add(ControllerNode, parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])
    node._command_pub = Capture(Float64)
    follow_stamps(node)
    if clock is not None:
        node.watchdog.now_ns = clock
    return node


def finite_output(published) -> bool:
    return all(math.isfinite(v) for entry in published for arr in entry for v in arr)


# -- angle_filter ------------------------------------------------------------------------------
def test_filter_drops_each_kind_of_bad_reading_and_counts_it(ros):
    filt = make_filter(ros)
    bad = [
        ("joint_missing", JointState(name=["knee"], position=[0.1])),
        ("joint_missing", JointState()),                                              # all empty
        ("arrays_mismatched", JointState(name=[JOINT])),                              # no position
        ("arrays_mismatched", JointState(name=[JOINT, "knee"], position=[0.1])),      # one short
        ("arrays_mismatched", JointState(name=[JOINT], position=[0.1], velocity=[0.0, 1.0])),
        ("non_finite", reading(0, math.nan)),
        ("non_finite", reading(0, -math.inf)),
        ("out_of_range", reading(0, 1.0e10)),                                     # finite but no angle
        ("out_of_range", reading(0, -3.2)),                                       # beyond -pi
    ]
    for _, msg in bad:
        filt._on_measurement(wire(msg))
    assert filt._pub.got == [] and filt.updates == 0
    expected = {}
    for reason, _ in bad:
        expected[reason] = expected.get(reason, 0) + 1
    for reason, n in expected.items():
        assert filt.health.rejected[reason] == n, reason
    filt._on_measurement(wire(reading(10, 0.1)))
    filt._on_measurement(wire(reading(10, 0.2)))          # repeated stamp
    filt._on_measurement(wire(reading(9, 0.2)))           # backwards
    two = JointState(name=["knee", JOINT], position=[5.0, 0.3], velocity=[], effort=[])
    two.header.stamp = names.ns_to_stamp(11 * MS)
    filt._on_measurement(wire(two))                       # the joint's own entry of a multi-joint message
    assert filt.health.rejected["stamp_repeated"] == 1 and filt.health.rejected["stamp_backwards"] == 1
    assert len(filt._pub.got) == 2 and filt.updates == 2
    assert filt.health.dropped == len(bad) + 2 and filt.health.rejected["internal_error"] == 0


def test_filter_answers_a_resend_of_its_last_reading_with_the_same_estimate(ros):
    """The lock-step plant re-sends sample 0 until the loop answers: the very bytes again get the
    same estimate, the estimator does not move; a different reading with that stamp is dropped."""
    filt = make_filter(ros)
    for k, y in ((0, 0.1), (1, 0.2)):
        filt._on_measurement(wire(reading(k, y)))
    again = wire(reading(1, 0.2))
    filt._on_measurement(again)
    filt._on_measurement(again)
    assert len(filt._pub.got) == 4 and filt._pub.got[1] == filt._pub.got[2] == filt._pub.got[3]
    assert filt.health.events["resends_answered"] == 2 and filt.updates == 2 and filt.health.dropped == 0
    filt._on_measurement(wire(reading(1, 0.3)))              # same stamp, another reading
    assert filt.health.rejected["stamp_repeated"] == 1 and len(filt._pub.got) == 4
    filt._on_measurement(wire(reading(2, 0.3)))
    reference = TrackingFilter(1e-3, FilterParameters())
    for y in (0.1, 0.2, 0.3):
        want = reference.update(y)
    assert filt._pub.got[-1] == ((want.angle,), (want.velocity,), (want.acceleration,))
    last = wire(reading(2, 0.3))
    [result] = ros.set_parameters(filt, position_max=0.25)      # the cached answer no longer holds
    assert result.successful
    filt._on_measurement(last)
    assert len(filt._pub.got) == 5 and filt.health.rejected["out_of_range"] == 1     # checked anew


def test_controller_answers_a_resend_of_its_last_estimate_with_the_same_command(ros):
    ctrl = make_controller(ros)
    for k in range(3):
        ctrl._on_state(wire(estimate(k, 0.01 * k)))
    again = wire(estimate(2, 0.02))
    ctrl._on_state(again)
    got = ctrl._command_pub.got
    assert len(got) == 4 and got[3] == got[2] and ctrl.updates == 3
    assert ctrl.health.events["resends_answered"] == 1 and ctrl.health.dropped == 0
    ctrl._on_state(wire(estimate(2, 0.05)))                  # same stamp, another estimate: dropped
    assert ctrl.health.rejected["stamp_repeated"] == 1 and len(got) == 4
    ctrl._on_reset(Trigger.Request(), Trigger.Response())
    ctrl._on_state(again)                                     # after a reset: no cached answer
    assert ctrl.health.rejected["stamp_repeated"] == 2 and len(got) == 4


def test_filter_bridges_short_gaps_and_reinitialises_after_long_ones(ros):
    filt = make_filter(ros, max_missed_samples=3)
    ys = {k: 0.01 * k * k for k in range(40)}
    for k in (0, 1, 2, 5):                  # 3 and 4 missed: bridged
        filt._on_measurement(wire(reading(k, ys[k])))
    reference = TrackingFilter(1e-3, FilterParameters())
    for y in (ys[0], ys[1], ys[2], ys[2] + (ys[5] - ys[2]) / 3, ys[2] + 2 * (ys[5] - ys[2]) / 3, ys[5]):
        want = reference.update(y)
    assert filt._pub.got[-1] == ((want.angle,), (want.velocity,), (want.acceleration,))
    assert filt.health.events["samples_filled"] == 2 and filt.health.events["reinit_gap"] == 0
    filt._on_measurement(wire(reading(10, ys[10])))      # 4 missed > 3: re-initialised from the reading
    assert filt._pub.got[-1] == ((ys[10],), (0.0,), (0.0,))
    assert filt.health.events["reinit_gap"] == 1 and filt.health.dropped == 0


def test_filter_restarts_only_after_more_than_max_missed_consecutive_earlier_stamps(ros):
    filt = make_filter(ros, max_missed_samples=4)
    for k in range(1000, 1010):
        filt._on_measurement(wire(reading(k, 0.2)))
    filt._on_measurement(wire(reading(3, 0.5)))           # one stale message between good ones: dropped
    filt._on_measurement(wire(reading(1010, 0.2)))
    for k in range(6):                              # a restarted source: 0, 1, 2, ...
        filt._on_measurement(wire(reading(k, 0.1)))
    h = filt.health
    assert h.rejected["stamp_backwards"] == 1 + 4 and h.events["reinit_restart"] == 1
    assert filt._pub.got[-2] == ((0.1,), (0.0,), (0.0,))    # re-initialised at k = 4
    assert len(filt._pub.got) == 11 + 2


def test_filter_never_publishes_a_non_finite_estimate(ros):
    filt = make_filter(ros)
    filt._on_measurement(wire(reading(0, 0.0)))
    filt._on_measurement(wire(reading(1, 1.0e308)))       # finite, but no angle: never reaches the filter
    assert filt.health.rejected["out_of_range"] == 1 and len(filt._pub.got) == 1
    estimator = filt._estimator
    healthy_update = estimator.update
    estimator.update = lambda y: healthy_update(y * 1.0e308 * 10)      # an estimator that overflows
    filt._on_measurement(wire(reading(2, 0.5)))
    assert filt.health.rejected["estimate_non_finite"] == 1 and len(filt._pub.got) == 1
    estimator.update = healthy_update
    filt._on_measurement(wire(reading(3, 0.25)))          # restarts from this reading
    filt._on_measurement(wire(reading(4, 0.25)))
    assert finite_output(filt._pub.got) and filt._pub.got[-2] == ((0.25,), (0.0,), (0.0,))


# -- controller --------------------------------------------------------------------------------
def test_controller_drops_bad_estimates_and_publishes_nothing_for_them(ros):
    ctrl = make_controller(ros)
    ctrl._on_state(wire(estimate(0)))
    bad = [
        ("joint_missing", JointState(name=["knee"], position=[0.0], velocity=[0.0], effort=[0.0])),
        ("arrays_mismatched", JointState(name=[JOINT], position=[0.0], velocity=[0.0])),
        ("arrays_mismatched", JointState(name=[JOINT], position=[0.0, 1.0], velocity=[0.0], effort=[0.0])),
        ("non_finite", estimate(1, 0.0, math.nan, 0.0)),
        ("non_finite", estimate(1, 0.0, 0.0, math.inf)),
        ("stamp_repeated", estimate(0, 0.01)),       # another estimate with that stamp (the very bytes are a re-send)
        ("stamp_backwards", estimate(-3)),
    ]
    for _, msg in bad:
        ctrl._on_state(wire(msg))
    assert len(ctrl._command_pub.got) == 1
    for reason in {r for r, _ in bad}:
        assert ctrl.health.rejected[reason] == sum(1 for r, _ in bad if r == reason), reason
    ctrl._on_state(wire(estimate(3)))                     # 2 missed: stepped as consecutive
    assert ctrl.health.events["samples_missed"] == 2 and ctrl.health.events["history_resets"] == 0
    ctrl._on_state(wire(estimate(20)))                    # 16 missed: memory cleared first
    assert ctrl.health.events["history_resets"] == 1
    assert ctrl.controller._s_rate == 0.0           # no ds/dt across the gap
    assert all(math.isfinite(u) and abs(u) <= LIMIT for u in ctrl._command_pub.got)


def test_controller_non_finite_law_output_publishes_null_and_resets_the_law(ros):
    # A plausible estimate cannot overflow the law any more (an absurd one is dropped first), so
    # the law is made to return NaN once: the node's guard must still null the valve and reset it.
    ctrl = make_controller(ros)
    for k in range(5):
        ctrl._on_state(wire(estimate(k, 0.01, 0.1, 0.0)))
    law_update = ctrl.controller.update
    ctrl.controller.update = lambda est, ref: dataclasses.replace(law_update(est, ref), command=math.nan)
    ctrl._on_state(wire(estimate(5, 0.01, 0.1, 0.0)))
    assert ctrl._command_pub.got[-1] == 0.0 and ctrl.health.events["law_non_finite"] == 1
    p = ctrl.controller.params
    assert ctrl.controller.phi_hat == [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
    ctrl.controller.update = law_update
    ctrl._on_state(wire(estimate(6, 0.0, 0.0, 0.0)))
    assert math.isfinite(ctrl._command_pub.got[-1]) and ctrl._command_pub.got[-1] != 0.0


# The attack values: finite but absurd position, velocity, acceleration (15.2).
IMPLAUSIBLE = [(1.0e300, 0.0, 0.0), (-1.0e300, 0.0, 0.0), (0.0, 1.0e300, 0.0), (0.0, 0.0, -1.0e300),
               (1.0e300, -1.0e300, 1.0e300), (1.5, 0.0, 0.0), (0.0, 100.0, 0.0), (0.0, 0.0, 5000.0)]


def test_controller_drops_implausible_estimates_so_a_stream_of_them_nulls_the_valve(ros):
    limits = ControllerNodeParameters()
    plant = PlantParameters()
    # The defaults derive from the plant: end stops + 0.1 rad, 3 x (4)/(5) no-load velocity, 3 x P_s A R / J.
    assert limits.position_max == pytest.approx(plant.end_stop_max + 0.1)
    assert limits.velocity_limit == pytest.approx(3 * 0.342 * 1.26e-4 * 10.0 / (0.24e-3 * 0.0635), rel=1e-3)
    assert limits.acceleration_limit == pytest.approx(3 * 4.0e6 * 0.24e-3 * 0.0635 / 0.06, rel=1e-3)
    clock = FakeClock()
    ctrl = make_controller(ros, clock, diagnostics_period=0.0)
    _run(ctrl, clock, range(50))
    sent = len(ctrl._command_pub.got)
    for j, x in enumerate(IMPLAUSIBLE):              # each alone: dropped, nothing published for it
        ctrl._on_state(wire(estimate(50 + j, *x)))
    assert len(ctrl._command_pub.got) == sent
    assert ctrl.health.rejected["implausible"] == len(IMPLAUSIBLE)
    # A stream of them is like no estimate at all: the watchdog nulls the valve; never +-10 V.
    for j in range(40):
        clock.ns += MS
        ctrl._on_state(wire(estimate(60 + j, *IMPLAUSIBLE[j % len(IMPLAUSIBLE)])))
        if j % 2:
            ctrl._on_watchdog()
    assert ctrl.watchdog.trips == 1 and ctrl._command_pub.got[-1] == 0.0
    assert all(abs(u) < 1.0 for u in ctrl._command_pub.got)
    status = ctrl.health.status()
    assert status.level == DiagnosticStatus.ERROR and "implausible" in status.message


def _ros_time_estimate(t_ns: int, x1: float = 0.01, x2: float = 0.05) -> JointState:
    msg = JointState(name=[JOINT], position=[x1], velocity=[x2], effort=[0.0])
    msg.header.stamp = names.ns_to_stamp(t_ns)
    return msg


def test_controller_far_future_stamps_cannot_disable_control(ros):
    # The attack: estimates stamped in 2038, then normal stamps again. With the node's
    # own clock (stamps at its time of day), every 2038 stamp is dropped (stamp_implausible) and
    # control goes on; the stamp sequence and the ramp never see them.
    clock = FakeClock()
    ctrl = ros.add(ControllerNode, parameter_overrides=[Parameter("diagnostics_period", value=0.0)])
    ctrl._command_pub = Capture(Float64)
    ctrl.watchdog.now_ns = clock
    now = ctrl.clock_ns()
    ctrl.clock_ns = lambda: now + (clock.ns - 1_000_000_000)     # the node's ROS clock, stepped with the fake
    year_2038 = 2_147_483_647 * 1_000_000_000
    k = 0

    def run(n: int, stamp_of) -> None:
        nonlocal k
        for _ in range(n):
            clock.ns += MS
            ctrl._on_state(wire(_ros_time_estimate(stamp_of(k))))
            ctrl._on_watchdog()
            k += 1
    run(100, lambda i: now + i * MS)
    sent = len(ctrl._command_pub.got)
    run(50, lambda i: year_2038 + i * MS)
    assert ctrl.health.rejected["stamp_implausible"] == 50 and ctrl._stamps.last_ns < now + 1_000_000_000
    run(100, lambda i: now + i * MS)
    after = ctrl._command_pub.got[sent:]
    assert ctrl._ramp_from_ns is None and ctrl.health.events["restarts"] == 0
    assert all(u != 0.0 for u in after[-50:]) and ctrl.watchdog.state == Watchdog.OK
    assert "stuck" not in ctrl.health.status().message
    # A far past stamp likewise.
    run(3, lambda i: now - 3_600_000_000_000 + i * MS)
    assert ctrl.health.rejected["stamp_implausible"] == 53


def test_controller_restart_clears_a_resume_ramp_held_at_a_future_stamp(ros):
    # Old behaviour: a ramp started at a later stamp line scaled every command of an earlier
    # (restarted) stamp line to exactly 0 V, for good. Now a restart clears the ramp, a stamp
    # before the ramp's start starts the ramp again, and a held 0 V shows as ERROR.
    clock = FakeClock()
    ctrl = make_controller(ros, clock, diagnostics_period=0.0, resume_ramp_time=0.01, stamp_tolerance=60.0)
    _run(ctrl, clock, range(100))
    _run(ctrl, clock, [None] * 30)                     # trip
    _run(ctrl, clock, range(30_000, 30_005))           # resumes on a later stamp line: the ramp starts there
    assert ctrl._ramp_from_ns == 30_000 * MS
    _run(ctrl, clock, range(200, 300))                 # the source restarted on the old line
    assert ctrl.health.events["restarts"] == 1 and ctrl._ramp_from_ns is None
    tail = ctrl._command_pub.got[-50:]
    assert all(u != 0.0 for u in tail)
    ctrl._ramp_from_ns = 10**15                        # a ramp start ahead of the stamps (however it got there)
    _run(ctrl, clock, range(300, 320))
    assert ctrl._ramp_from_ns is None and ctrl._command_pub.got[-1] != 0.0


def test_controller_stuck_states_show_as_error_on_diagnostics(ros):
    clock = FakeClock()
    ctrl = make_controller(ros, clock, diagnostics_period=0.0)
    _run(ctrl, clock, range(50))
    assert "stuck" not in ctrl.health.status().message
    # Every estimate rejected (here: wrong joint) for more than STUCK_SAMPLES while the watchdog is fed
    # by nothing: already ERROR by the watchdog; the stuck line says why.
    for j in range(STUCK_SAMPLES + 5):
        ctrl._on_state(wire(JointState(name=["knee"], position=[0.0], velocity=[0.0], effort=[0.0])))
    status = ctrl.health.status()
    assert status.level == DiagnosticStatus.ERROR and "all rejected" in status.message
    _run(ctrl, clock, range(60, 80))
    # The law's command non-zero but 0 V published (a ramp that never ends, however caused).
    ctrl._ramp_from_ns = 0
    ctrl._ramp_scale = lambda stamp_ns: 0.0           # a ramp stuck at 0 (the old 2038 state)
    _run(ctrl, clock, range(80, 80 + STUCK_SAMPLES + 5))
    assert ctrl._command_pub.got[-1] == 0.0
    status = ctrl.health.status()
    assert status.level == DiagnosticStatus.ERROR and "held at 0 V" in status.message, status.message


def _run(ctrl: ControllerNode, clock: FakeClock, ks, check_every_ms: int = 2, x=(0.01, 0.05, 0.0)):
    """Estimates at stamps ``ks`` (1 ms of fake time apart), watchdog checks every ``check_every_ms``."""
    for k in ks:
        clock.ns += MS
        if k is not None:
            ctrl._on_state(wire(estimate(k, *x)))
        if (clock.ns // MS) % check_every_ms == 0:
            ctrl._on_watchdog()


@pytest.mark.parametrize("law", ["afsmc", "pid"])
def test_controller_watchdog_nulls_the_valve_and_resumes_with_cleared_memory(ros, law):
    clock = FakeClock()
    ctrl = make_controller(ros, clock, law=law, diagnostics_period=0.0)
    assert ctrl.watchdog.state == Watchdog.WAITING
    _run(ctrl, clock, [None] * 20)                  # nothing yet: waiting, no command
    assert ctrl._command_pub.got == [] and ctrl.watchdog.trips == 0
    _run(ctrl, clock, range(100))
    assert ctrl.watchdog.state == Watchdog.OK and all(u != 0.0 for u in ctrl._command_pub.got)
    phi_before = list(getattr(ctrl.controller, "phi_hat", []))
    sent = len(ctrl._command_pub.got)
    last_input = clock.ns
    first_null = None
    for _ in range(30):                             # the filter stops
        _run(ctrl, clock, [None])
        if first_null is None and len(ctrl._command_pub.got) > sent:
            first_null = clock.ns
    nulls = ctrl._command_pub.got[sent:]
    assert nulls and set(nulls) == {0.0}
    # At the first check (every 2 ms here) after the timeout, then at every check.
    assert TIMEOUT_NS < first_null - last_input <= TIMEOUT_NS + 2 * MS
    assert ctrl.watchdog.trips == 1 and ctrl.health.events["null_commands"] == len(nulls) >= 10
    status = ctrl.health.status()
    assert status.level == DiagnosticStatus.ERROR and status_values(status)["watchdog"] == "tripped"
    _run(ctrl, clock, range(130, 131))              # estimates return
    assert ctrl.watchdog.state == Watchdog.OK and ctrl.watchdog.resumes == 1
    assert ctrl.health.events["history_resets"] == 1
    assert ctrl._command_pub.got[-1] != 0.0
    # The long-term state is back at the last healthy checkpoint (here the initial state: fewer
    # than a checkpoint window of clean samples before the trip) and held while recovering.
    assert ctrl.recovery.restores == 1 and ctrl.recovery.recovering
    if law == "afsmc":
        p = ctrl.controller.params
        assert ctrl.controller._s_rate == 0.0
        assert phi_before != [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
        assert ctrl.controller.phi_hat == [p.phi_1_initial, p.phi_2_initial, p.phi_3_initial]
    else:
        c = ctrl.controller
        assert isinstance(c, Pid) and c._integral == 0.0


@pytest.mark.parametrize("law", ["afsmc", "pid"])
def test_controller_re_engages_over_resume_ramp_time_after_a_trip(ros, law):
    # Two controllers fed the same estimates: without the ramp and with a 10-sample ramp. The law
    # does not see its published command, so the ramped commands are the law's scaled by 1/10..10/10.
    runs = {}
    for ramp in (0.0, 0.01):
        clock = FakeClock()
        ctrl = make_controller(ros, clock, law=law, diagnostics_period=0.0, resume_ramp_time=ramp)
        _run(ctrl, clock, range(100))
        sent = len(ctrl._command_pub.got)
        _run(ctrl, clock, [None] * 30)                 # the watchdog trips
        assert ctrl.watchdog.trips == 1
        _run(ctrl, clock, range(130, 150))             # estimates are back
        runs[ramp] = ctrl._command_pub.got[:sent], [u for u in ctrl._command_pub.got[sent:] if u != 0.0]
    (before_0, after_0), (before_r, after_r) = runs[0.0], runs[0.01]
    assert before_r == before_0 and len(after_r) == len(after_0) == 20      # no ramp at the first start
    assert after_0[0] != 0.0 and all(abs(u) <= LIMIT for u in after_r)
    assert after_r[:10] == pytest.approx([u * (j + 1) / 10 for j, u in enumerate(after_0[:10])], rel=1e-9)
    assert after_r[10:] == after_0[10:]


def test_watchdog_unit_rules():
    clock = FakeClock(0)
    wd = Watchdog(0.005, clock)
    assert not wd.check() and wd.state == "waiting"
    wd.feed()
    clock.ns = 4 * MS
    assert not wd.check()
    clock.ns = 20 * MS                              # this check itself is 16 ms late: one more chance
    assert not wd.check() and wd.state == "ok"
    clock.ns = 21 * MS
    assert wd.check() and wd.tripped and wd.trips == 1
    assert not wd.check()                           # trips once
    assert wd.feed() and wd.resumes == 1 and wd.state == "ok"


def test_watchdog_after_a_stream_of_inputs_with_no_checks():
    # The controller's timer is restarted by every input, so the first check comes half a timeout
    # after the last one: an input counts as the node running, that check is no stall, and the
    # next one trips.
    clock = FakeClock(0)
    wd = Watchdog(0.005, clock)
    wd.feed()
    clock.ns = 2 * MS
    assert not wd.check()
    for k in range(3, 51):
        clock.ns = k * MS
        wd.feed()
    clock.ns = 53 * MS
    assert not wd.check()                           # 3 ms after the last input: neither stall nor trip
    clock.ns = 55 * MS + 1
    assert wd.check() and wd.trips == 1             # 5 ms + 1 ns: trips at the second check
    stalled = Watchdog(0.005, clock)
    stalled.feed()
    clock.ns += 6 * MS                              # the node ran neither check nor input for 6 ms
    assert not stalled.check() and stalled.state == "ok"


def test_controller_watchdog_timer_sleeps_until_the_first_estimate_and_while_they_flow(ros):
    ctrl = ros.add(ControllerNode, parameter_overrides=[Parameter("diagnostics_period", value=0.0)])
    ctrl._command_pub = Capture(Float64)
    follow_stamps(ctrl)
    ros.spin_for(0.05)
    assert ctrl.watchdog.checks == 0 and ctrl.watchdog.state == Watchdog.WAITING     # not started yet
    sent = []

    def publish_estimate() -> None:
        if len(sent) < 500:
            ctrl._on_state(wire(estimate(len(sent), 0.01, 0.0, 0.0)))
            sent.append(time.monotonic_ns())

    timer = ros.probe.create_timer(1.0e-3, publish_estimate)
    assert ros.spin_until(lambda: len(sent) >= 500, 20.0)
    ros.probe.destroy_timer(timer)
    # 0.5 s of estimates: a free-running check every 2.5 ms would have run about 200 times; the
    # restarted timer fires only where the stream paused for half a timeout.
    allowed = sum((b - a) // (TIMEOUT_NS // 2) for a, b in zip(sent, sent[1:]))   # 0 on an idle machine
    assert ctrl.watchdog.checks <= allowed + 5 < 100, (ctrl.watchdog.checks, allowed)
    checks, trips = ctrl.watchdog.checks, ctrl.watchdog.trips
    assert ros.spin_until(lambda: ctrl.watchdog.tripped and ctrl.health.events["null_commands"] >= 3, 5.0)
    assert ctrl.watchdog.trips == trips + 1 and ctrl.watchdog.checks > checks
    assert ctrl._command_pub.got[-1] == 0.0


def test_stamp_sequence_rules():
    seq = StampSequence(MS, max_missed=2)
    assert [seq.classify(k * MS)[0] for k in (5, 6, 6, 4, 9, 12, 16)] == [
        "first", "next", "repeat", "backwards", "gap", "gap", "jump"]
    assert seq.classify(17 * MS + MS // 3) == ("next", 0)
    assert [seq.classify(k * MS)[0] for k in (1, 2, 3)] == ["backwards", "backwards", "restart"]


def test_warnings_are_throttled_never_one_per_sample(ros):
    filt = make_filter(ros)
    lines = []

    class Logger:
        def warning(self, text):
            lines.append(text)
        error = info = warning
    filt.health.log = ThrottledLog(Logger(), interval=60.0)
    for k in range(500):
        filt._on_measurement(wire(reading(k, math.nan)))
        filt._on_measurement(wire(JointState(name=["knee"], position=[0.0])))
    assert filt.health.rejected["non_finite"] == 500 and filt.health.rejected["joint_missing"] == 500
    assert len(lines) == 2                          # one per kind of fault and interval


# -- plant_sim ---------------------------------------------------------------------------------
@pytest.mark.parametrize("policy, expected", [("hold", 0.3), ("null", 0.0)])
def test_plant_replaces_non_finite_commands_per_policy_and_clamps(ros, policy, expected):
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[
        Parameter("invalid_command_policy", value=policy), Parameter("diagnostics_period", value=0.0)])
    plant.start()
    plant.scheduler.guard.stop()          # the command watchdog's thread: no trip between the manual ticks
    plant._on_command(wire(Float64(data=0.3)))
    for bad in (math.nan, math.inf, -math.inf):
        plant._on_tick()
        plant._on_command(wire(Float64(data=bad)))
        assert plant._command == expected and plant._state.applied_command == expected
    limit = PlantParameters().valve_limit
    plant._on_tick()
    plant._on_command(wire(Float64(data=-1.0e6)))
    assert plant._command == -limit
    assert plant.health.rejected["non_finite"] == 3 and plant.health.events["clamped"] == 1
    assert plant.stats.rejected == 3 and plant.stats.clamped == 1
    plant._on_tick()
    plant._on_command(wire(Float64(data=0.3)))
    for garbage in (b"", b"\x00\x01\x00\x00\x00", b"\x07" * 12):      # bytes that are no Float64
        plant._on_tick()
        plant._on_command(garbage)
        assert plant._command == expected and plant._state.applied_command == expected
    assert plant.health.rejected["malformed"] == 3 and plant.health.rejected["non_finite"] == 3


GARBAGE = [b"", b"\x00", b"\x00\x01\x00\x00", b"\x00\x01\x00\x00" + b"\xff" * 40,
           wire(JointState(name=[JOINT], position=[0.1]))[:30], wire(Float64(data=0.5))]


def test_filter_and_controller_drop_bytes_that_are_not_a_joint_state(ros):
    filt, ctrl = make_filter(ros), make_controller(ros)
    for data in GARBAGE:
        filt._on_measurement(data)
        ctrl._on_state(data)
    assert filt._pub.got == [] and ctrl._command_pub.got == []
    for node in (filt, ctrl):
        assert node.health.rejected["malformed"] == len(GARBAGE) and node.health.dropped == len(GARBAGE)
    filt._on_measurement(wire(reading(0, 0.1)))       # and the next good input is handled
    ctrl._on_state(wire(estimate(0)))
    assert len(filt._pub.got) == 1 and len(ctrl._command_pub.got) == 1


def test_plant_command_watchdog_nulls_the_valve_and_resumes(ros):
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[
        Parameter("command_timeout", value=0.01), Parameter("diagnostics_period", value=0.0)])
    plant.start()
    assert plant.command_watchdog.state == "waiting"
    plant._on_command(wire(Float64(data=0.5)))
    plant._on_tick()
    assert plant._command == 0.5 and plant.command_watchdog.state == "ok"
    for _ in range(3):
        plant._on_command(wire(Float64(data=math.nan)))   # invalid commands do not feed the watchdog
        time.sleep(0.004)
        plant._on_tick()
    time.sleep(0.012)                               # the watchdog thread trips meanwhile
    assert plant.command_watchdog.tripped
    plant._on_command(wire(Float64(data=math.nan)))  # answered at null now, whatever the policy
    assert plant._command == 0.0 and plant._state.applied_command == 0.0
    plant._on_tick()
    plant._on_tick()
    assert plant._state.applied_command == 0.0      # the joint holds
    assert plant.health.status().level == DiagnosticStatus.ERROR
    # A straggler answering the current sample, then a queued burst within the same sample: the
    # valve stays at null (command_resume_samples = 3 consecutive answered samples are needed).
    plant._on_command(wire(Float64(data=0.2)))
    for _ in range(5):
        plant._on_command(wire(Float64(data=0.2)))
    assert plant.command_watchdog.tripped and plant._state.applied_command == 0.0
    assert plant.health.events["resume_pending"] == 6
    plant._on_tick()
    plant._on_tick()                                # this sample gets no answer: the streak restarts
    for j in range(3):
        assert plant.command_watchdog.tripped and plant._state.applied_command == 0.0, j
        plant._on_command(wire(Float64(data=0.2)))
        if j < 2:
            plant._on_tick()
    assert plant.command_watchdog.state == "ok" and plant.command_watchdog.resumes == 1
    assert plant._state.applied_command == 0.2
    assert plant.health.events["resume_pending"] == 8


def _tripped_plant(ros, resume_samples: int) -> PlantSimulator:
    """A real-time plant whose command watchdog (5 ms) has tripped after one valid command."""
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[
        Parameter("command_timeout", value=0.005), Parameter("command_resume_samples", value=resume_samples),
        Parameter("diagnostics_period", value=0.0)])
    plant.start()
    plant._on_command(wire(Float64(data=0.5)))
    plant._on_tick()
    time.sleep(0.008)
    plant._on_tick()                                # late itself: one more chance for the commands
    plant._on_tick()
    assert plant.command_watchdog.tripped
    return plant


def test_plant_first_valid_command_resumes_with_command_resume_samples_1(ros):
    plant = _tripped_plant(ros, 1)
    plant._on_command(wire(Float64(data=0.2)))
    assert plant.command_watchdog.state == "ok" and plant._state.applied_command == 0.2
    assert plant.health.events["resume_pending"] == 0


def test_plant_invalid_answer_breaks_the_consecutive_valid_answers_needed_to_resume(ros):
    plant = _tripped_plant(ros, 3)
    for j, u in enumerate((0.2, math.nan, 0.2, 0.2)):      # valid, invalid, then only two valid in a row
        plant._on_command(wire(Float64(data=u)))
        plant._on_tick()
        assert plant.command_watchdog.tripped, j
    plant._on_command(wire(Float64(data=0.2)))              # the third valid answer in a row
    assert plant.command_watchdog.state == "ok" and plant._state.applied_command == 0.2


def test_plant_second_command_within_a_sample_acts_from_the_start_of_the_next(ros):
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[Parameter("diagnostics_period", value=0.0)])
    plant.start()
    plant._on_command(wire(Float64(data=1.0)))     # answers sample 0: integrates it
    plant._on_command(wire(Float64(data=2.0)))     # a second one within sample 0
    assert plant.stats.extra == 1
    assert plant._state.applied_command == 2.0     # what the valve has from now on (ground truth)
    plant._on_tick()
    steps = []
    step = plant._plant.step
    plant._plant.step = lambda command, delay: steps.append(plant._plant.state().applied_command) or step(command, delay)
    plant._on_command(wire(Float64(data=3.0)))     # answers sample 1: until its delay, 2.0 acts
    assert steps == [2.0] and plant._state.applied_command == 3.0


def test_lockstep_timeout_changed_live_changes_how_often_it_is_checked(ros):
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[Parameter("lockstep", value=True)])
    plant.start()
    assert plant.scheduler.timer.timer_period_ns == 50_000_000          # min(50 ms, lockstep_timeout / 4), 1 s
    assert all(r.successful for r in ros.set_parameters(plant, lockstep_timeout=0.02))
    assert ros.spin_until(lambda: plant._local.lockstep_timeout == 0.02, 2.0)   # taken while it waits
    assert plant.scheduler.timer.timer_period_ns == 5_000_000


# -- /diagnostics ------------------------------------------------------------------------------
def test_every_node_reports_on_the_absolute_diagnostics_topic(ros):
    fast = [Parameter("diagnostics_period", value=0.05)]
    nodes = [ros.add(PlantSimulator, autostart=False, parameter_overrides=fast),
             ros.add(AngleFilter, parameter_overrides=fast),
             ros.add(ControllerNode, parameter_overrides=fast)]
    got: dict[str, DiagnosticStatus] = {}

    def on_diag(msg: DiagnosticArray) -> None:
        for status in msg.status:
            got[status.name] = status
    ros.probe.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    wanted = {f"{ros.namespace}/{n}: loop" for n in ("plant_sim", "angle_filter", "controller")}
    assert ros.spin_until(lambda: wanted <= set(got), 10.0), set(got)
    nodes[1]._on_measurement(wire(reading(0, math.nan)))
    assert ros.spin_until(lambda: status_values(got[f"{ros.namespace}/angle_filter: loop"]).get(
        "rejected.non_finite") == "1", 5.0)
    values = status_values(got[f"{ros.namespace}/controller: loop"])
    for key in ("loop_rate_hz", "missed_deadlines", "rejected.non_finite", "watchdog", "watchdog_trips"):
        assert key in values, key
    assert values["watchdog"] == "waiting"
    plant_values = status_values(got[f"{ros.namespace}/plant_sim: loop"])
    assert {"watchdog", "in_time", "late", "rejected.non_finite", "clamped"} <= set(plant_values)


def test_a_report_due_while_the_loop_runs_waits_for_the_end_of_the_next_input(ros):
    filt = make_filter(ros)
    order: list[str] = []
    filt._pub.publish = lambda data: order.append("estimate")
    filt.health._pub = type("Reports", (), {"publish": lambda self, msg: order.append("report")})()
    health = filt.health
    health.report_due()                             # no input yet: at once
    assert order == ["report"]
    filt._on_measurement(wire(reading(1, 0.1)))
    health.report_due()                             # the loop runs: after the next input's output
    assert order == ["report", "estimate"] and health.report_pending
    filt._on_measurement(wire(reading(2, 0.1)))
    assert order == ["report", "estimate", "estimate", "report"] and not health.report_pending
    health.report_due()
    health.report_due()                             # deferred for a whole period: at once
    assert order[-1] == "report" and order.count("report") == 3 and not health.report_pending
    time.sleep(2 * health.deadline_ns * 1e-9)       # the loop stopped: at once
    health.report_due()
    assert order.count("report") == 4 and not health.report_pending


@given(st.integers(1, 40), st.lists(st.integers(-10**15, 10**15), max_size=120), st.integers(0, 60))
def test_sample_window_keeps_the_most_recent_samples_in_order(capacity, values, n):
    window = SampleWindow(capacity)
    for v in values:
        window.append(v)
    kept = values[-capacity:]
    assert len(window) == len(kept)
    assert window.recent().tolist() == kept
    assert window.recent(n).tolist() == (kept[-n:] if n else [])


def test_loop_statistics_summary_takes_the_last_samples():
    stats = LoopStatistics(window=100)
    for k in range(250):
        stats.latency_ns.append(1000 * k)                  # 0 .. 249 us
        stats.period_ns.append(1_000_000 + 1000 * (k % 2))  # 0 or 1 us of jitter
    s = stats.summary(1.0e-3, last=51)
    assert s["latency_p50_us"] == pytest.approx(224.0) and s["latency_p99_us"] == pytest.approx(248.5)
    assert s["jitter_p50_us"] == pytest.approx(1.0) and s["jitter_p99_us"] == pytest.approx(1.0)
    assert stats.summary(1.0e-3)["latency_p50_us"] == pytest.approx(199.5)       # the 100 kept


# -- lock-step: the controller watchdog runs on sim time -----------------------------------------
def test_lockstep_watchdog_never_fires_spuriously_and_nulls_when_the_plant_runs_without_estimates(ros):
    sim = [Parameter("use_sim_time", value=True)]
    plant = ros.add(PlantSimulator, autostart=False, parameter_overrides=[
        Parameter("lockstep", value=True), Parameter("lockstep_timeout", value=0.02)])
    filt = ros.add(AngleFilter, parameter_overrides=sim)
    ctrl = ros.add(ControllerNode, parameter_overrides=sim)
    assert ros.spin_until(lambda: plant.connected() and filt.subscribers() >= 1, 10.0)
    plant.start()
    assert ros.spin_until(lambda: plant.sample_index >= 300, 20.0)
    assert ctrl.watchdog.trips == 0 and ctrl.health.events["null_commands"] == 0 and plant.stats.timeouts == 0
    # The filter goes away: the plant times out (valve at null); sim time advances, so the
    # controller's watchdog trips on sim time and its 0 V answers the following samples.
    ros.executor.remove_node(filt)
    ros.nodes.remove(filt)
    filt.destroy_node()
    assert ros.spin_until(lambda: ctrl.watchdog.trips == 1 and ctrl.health.events["null_commands"] >= 3, 20.0)
    assert plant.stats.timeouts >= 1 and plant._command == 0.0
    assert ctrl.health.status().level == DiagnosticStatus.ERROR
    # A new filter: estimates return, the controller resumes with cleared memory.
    ros.add(AngleFilter, node_name="angle_filter", parameter_overrides=sim)
    resumed_at = plant.sample_index
    assert ros.spin_until(lambda: ctrl.watchdog.resumes == 1 and plant.sample_index > resumed_at + 100, 20.0)
    assert ctrl.watchdog.state == "ok" and ctrl.health.events["history_resets"] == 1


def test_sim_time_watchdog_ages_estimates_by_their_stamps_so_a_coarse_clock_never_trips_it(ros):
    # /clock every 10 samples (plant_sim's default clock_period): sim time lags the stamps by up to
    # 9 ms, more than the 5 ms timeout. A check that comes just after a /clock, before that
    # sample's estimate, must not trip; aged by the clock at feed time it would.
    clock = FakeClock(0)
    ctrl = make_controller(ros, clock, use_sim_time=True, diagnostics_period=0.0)
    for k in range(100):
        clock.ns = (k // 10) * 10 * MS
        ctrl._on_state(wire(estimate(k, 0.01, 0.05)))
        if k % 10 == 9:
            clock.ns = (k + 1) * MS                 # the next /clock; its estimate is still on the way
            ctrl._on_watchdog()
            ctrl._on_watchdog()                     # (a second check: past the stall rule)
    assert ctrl.watchdog.trips == 0 and 0.0 not in ctrl._command_pub.got
    # The estimates stop while sim time goes on (the plant proceeds without commands).
    clock.ns = 110 * MS
    ctrl._on_watchdog()
    ctrl._on_watchdog()
    assert ctrl.watchdog.trips == 1 and ctrl._command_pub.got[-1] == 0.0


# -- hypothesis: arbitrary contents ------------------------------------------------------------
@pytest.fixture(scope="module")
def bare_nodes():
    """One filter, controller and plant on a private context, outputs captured; never spun."""
    context = Context()
    rclpy.init(context=context, args=[])
    common = {"context": context, "namespace": "/hypothesis", "use_global_arguments": False}
    no_report = [Parameter("diagnostics_period", value=0.0)]
    filt = AngleFilter(parameter_overrides=no_report, **common)
    ctrl = ControllerNode(parameter_overrides=no_report, **common)
    plant = PlantSimulator(autostart=False, parameter_overrides=no_report, **common)
    filt._pub = Capture()
    ctrl._command_pub = Capture(Float64)
    follow_stamps(ctrl)
    plant.start()
    try:
        yield filt, ctrl, plant
    finally:
        for node in (filt, ctrl, plant):
            node.destroy_node()
        context.try_shutdown()


anything = st.floats(allow_nan=True, allow_infinity=True)
plausible = st.one_of(st.floats(-4.0, 4.0), st.sampled_from([0.0, 1e-9, -0.35]))
extreme = st.sampled_from([1.0e308, -1.0e308, 1.7976931348623157e308, 5e-324, 1.0e154])
values = st.one_of(anything, plausible, plausible, extreme)
joint_names = st.lists(st.sampled_from([JOINT, "knee", ""]), max_size=3)


@st.composite
def joint_state_streams(draw, fields=("position", "velocity", "effort")):
    msgs = []
    k = draw(st.integers(0, 10_000))
    for _ in range(draw(st.integers(1, 25))):
        kind = draw(st.sampled_from(["good", "good", "good", "names", "arrays", "stamp"]))
        n_names = [JOINT] if kind != "names" else draw(joint_names)
        msg = JointState(name=n_names)
        for f in fields:
            if kind == "arrays":
                setattr(msg, f, draw(st.lists(values, max_size=3)))
            else:
                setattr(msg, f, draw(st.lists(values, min_size=len(n_names), max_size=len(n_names))))
        step = draw(st.sampled_from([1, 1, 1, 0, -1, 2, 4, 7, 50]))
        if kind == "stamp":
            sec, nanosec = draw(st.integers(-2 ** 31, 2 ** 31 - 1)), draw(st.integers(0, 2 ** 32 - 1))
            msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
        else:
            k += step
            msg.header.stamp = names.ns_to_stamp(max(k, 0) * MS)
        msgs.append(msg)
    return msgs


SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


@SETTINGS
@given(stream=joint_state_streams(fields=("position",)))
def test_hypothesis_filter_handler(bare_nodes, stream):
    filt = bare_nodes[0]
    filt.reset()
    filt._pub.got.clear()
    errors = filt.health.rejected["internal_error"]
    for msg in stream:
        filt._on_measurement(wire(msg))
    assert filt.health.rejected["internal_error"] == errors
    assert finite_output(filt._pub.got)


@SETTINGS
@given(stream=joint_state_streams(), checks=st.lists(st.integers(0, 12), min_size=25, max_size=25))
def test_hypothesis_controller_handler(bare_nodes, stream, checks):
    ctrl = bare_nodes[1]
    clock = FakeClock()
    ctrl.watchdog.now_ns = clock
    ctrl.watchdog.reset()
    ctrl._stamps.reset()
    ctrl.controller.reset()
    ctrl._command_pub.got.clear()
    errors = ctrl.health.rejected["internal_error"]
    for msg, pause_ms in zip(stream, checks):
        ctrl._on_state(wire(msg))
        clock.ns += pause_ms * MS
        ctrl._on_watchdog()
    assert ctrl.health.rejected["internal_error"] == errors
    assert all(math.isfinite(u) and abs(u) <= LIMIT for u in ctrl._command_pub.got)


@SETTINGS
@given(commands=st.lists(values, min_size=1, max_size=20), policy=st.sampled_from(["hold", "null"]))
def test_hypothesis_plant_command_handler(bare_nodes, commands, policy):
    plant = bare_nodes[2]
    plant._local = type(plant._local)(invalid_command_policy=policy)
    limit = plant._plant.params.valve_limit
    for u in commands:
        plant._on_command(wire(Float64(data=u)))
        assert math.isfinite(plant._command) and abs(plant._command) <= limit
        plant._on_tick()
        s = plant._state
        assert math.isfinite(s.applied_command) and abs(s.applied_command) <= limit
        assert all(math.isfinite(v) for v in (s.angle, s.velocity, s.pressure_1, s.pressure_2))


@SETTINGS
@given(stream=st.lists(st.binary(max_size=96), min_size=1, max_size=10))
def test_hypothesis_arbitrary_bytes_never_reach_the_last_line_of_defence(bare_nodes, stream):
    filt, ctrl, plant = bare_nodes
    errors = [filt.health.rejected["internal_error"], ctrl.health.rejected["internal_error"]]
    limit = plant._plant.params.valve_limit
    for data in stream:
        filt._on_measurement(data)
        ctrl._on_state(data)
        plant._on_command(data)
        assert math.isfinite(plant._command) and abs(plant._command) <= limit
    assert [filt.health.rejected["internal_error"], ctrl.health.rejected["internal_error"]] == errors
    assert finite_output(filt._pub.got)
    assert all(math.isfinite(u) and abs(u) <= LIMIT for u in ctrl._command_pub.got)


# -- hypothesis: arbitrary parameter values through the validation path --------------------------
@pytest.fixture(scope="module")
def parameter_nodes():
    context = Context()
    rclpy.init(context=context, args=[])
    common = {"context": context, "namespace": "/hypothesis_params", "use_global_arguments": False}
    nodes = {"angle_filter": AngleFilter(**common), "controller": ControllerNode(**common),
             "plant_sim": PlantSimulator(autostart=False, **common)}
    nodes["angle_filter"]._pub = Capture()
    nodes["controller"]._command_pub = Capture(Float64)
    nodes["plant_sim"].start()
    try:
        yield nodes
    finally:
        for node in nodes.values():
            node.destroy_node()
        context.try_shutdown()


def _value_for(spec):
    near = []
    for bound in (spec.low, spec.high):
        if bound is not None:
            near += [bound, bound * (1 + 1e-12) + 1e-300, bound * (1 - 1e-12) - 1e-300, -bound]
    generic = st.one_of(anything, st.integers(-2 ** 70, 2 ** 70), st.booleans(), st.text(max_size=6),
                        st.lists(anything, max_size=3), st.lists(st.integers(-5, 5), max_size=3))
    specific = [st.sampled_from(spec.choices)] if spec.choices else []
    if near:
        specific.append(st.sampled_from(near))
    if spec.kind is int and near:
        specific.append(st.integers(int(spec.low) - 2, int(spec.high) + 2))
    return st.one_of(generic, *specific)


@st.composite
def parameter_changes(draw, node_name):
    from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS
    from circhyd_ros.ros.parameters import ros_name
    specs = {ros_name(prefix, s.name): s for prefix, cls in NODE_PARAMETER_GROUPS[node_name].items()
             for s in cls.specs()}
    name = draw(st.sampled_from(sorted(specs)))
    return name, specs[name], draw(_value_for(specs[name]))


def _step_all(nodes, k: int) -> None:
    nodes["angle_filter"]._on_measurement(wire(reading(k, 0.01)))
    ctrl = nodes["controller"]
    ctrl.clock_ns = lambda: k * MS              # the node's clock at the estimate's stamp (plausible)
    ctrl._on_state(wire(estimate(k, 0.01, 0.0, 0.0)))
    plant = nodes["plant_sim"]
    plant._on_command(wire(Float64(data=ctrl._last_command)))
    plant._on_tick()


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_hypothesis_parameters_never_raise_and_keep_outputs_safe(parameter_nodes, data):
    node_name = data.draw(st.sampled_from(sorted(parameter_nodes)))
    node = parameter_nodes[node_name]
    name, spec, value = data.draw(parameter_changes(node_name))
    before = node.get_parameter(name).value
    [result] = node.set_parameters([Parameter(name, value=value)])
    after = node.get_parameter(name).value
    if not result.successful:
        assert after == before and result.reason
    else:
        assert spec.check(list(after) if spec.kind is list else after) is None, (name, after)
    k = data.draw(st.integers(0, 10 ** 6))
    _step_all(parameter_nodes, k)
    ctrl = parameter_nodes["controller"]
    limit = ctrl.get_parameter("plant.valve_limit").value
    assert all(math.isfinite(u) for u in ctrl._command_pub.got)
    assert not ctrl._command_pub.got or abs(ctrl._command_pub.got[-1]) <= limit
    assert finite_output(parameter_nodes["angle_filter"]._pub.got)
    plant = parameter_nodes["plant_sim"]
    assert math.isfinite(plant._state.applied_command)
    assert abs(plant._state.applied_command) <= plant._plant.params.valve_limit
    assert all(n.health.rejected.get("internal_error", 0) == 0 for n in parameter_nodes.values())
    ctrl._command_pub.got.clear()
    parameter_nodes["angle_filter"]._pub.got.clear()


def test_realtime_plant_starts_on_the_first_spin_not_in_its_constructor(ros):
    """So that sample 0's stamp is the instant the ticks begin, not the constructor's."""
    plant = ros.add(PlantSimulator)
    assert not plant.started
    assert ros.spin_until(lambda: plant.started and plant.sample_index >= 2, 5.0)
    assert not plant._start_timer.is_ready() and plant._start_timer.is_canceled()


def _stall(ros, seconds: float) -> None:
    """Block the executor for ``seconds`` once, from a callback (the plant misses its ticks)."""
    def block() -> None:
        timer.cancel()
        time.sleep(seconds)
    timer = ros.probe.create_timer(0.001, block)


def test_realtime_plant_simulates_the_ticks_a_stall_skips(ros):
    """The hardware does not stop when its simulator's process does: after a 60 ms stall the sample
    index, the stamps and the physics' own time are back on the wall clock's sample grid, and the
    samples of the skipped ticks were simulated (not published)."""
    plant = ros.add(PlantSimulator)
    ros.add(AngleFilter)
    ros.add(ControllerNode)
    stamps: list[int] = []
    ros.probe.create_subscription(JointState, names.MEASURED_JOINT_STATES,
                                  lambda m: stamps.append(names.stamp_to_ns(m.header.stamp)), names.LOOP_QOS)
    assert ros.spin_until(lambda: len(stamps) >= 100, 10.0)
    _stall(ros, 0.06)
    assert ros.spin_until(lambda: plant.stats.skipped >= 50, 5.0)
    ros.spin_for(0.1)
    due = (time.monotonic_ns() - plant.scheduler.tick_1_ns) / 1e6 + 1.0       # samples since sample 0, by the wall
    assert abs(plant.sample_index - due) <= 10        # without the catch-up: about 60 behind
    assert plant._plant.time == pytest.approx(plant.sample_index * 1e-3, abs=1.5e-3)
    assert plant.stats.samples + plant.stats.skipped == plant.sample_index + 1 and plant.stats.paused == 0
    assert plant.health.events["samples_skipped"] == plant.stats.skipped
    gaps = [b - a for a, b in zip(stamps, stamps[1:]) if b - a > 1_000_000]
    assert gaps and max(gaps) >= 50_000_000 and all(g % 1_000_000 == 0 for g in gaps)


def test_realtime_plant_pauses_the_physics_beyond_max_catch_up(ros, monkeypatch):
    monkeypatch.setattr(plant_schedulers, "MAX_CATCH_UP", 0.01)           # 10 samples at most
    plant = ros.add(PlantSimulator)
    assert ros.spin_until(lambda: plant.sample_index >= 50, 10.0)
    paused = plant.stats.paused
    _stall(ros, 0.06)
    assert ros.spin_until(lambda: plant.stats.paused >= paused + 40, 5.0)
    ros.spin_for(0.05)
    # the stamps jumped the whole stall, the physics 10 samples of it: it lags by the rest
    assert plant.sample_index * 1e-3 - plant._plant.time == pytest.approx(plant.stats.paused * 1e-3, abs=1.5e-3)
