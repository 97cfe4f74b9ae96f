"""``controller``: the control law (afsmc, asmc, smc, pid) between ``joint_states`` and ``valve_command``.

A managed (lifecycle) node, as ros2_control's controllers are: ``configure`` reads the
parameters, builds the law and creates its topics; inactive, it answers every accepted estimate
with 0 V (disarmed); ``activate`` arms it; ``deactivate`` is the disarm (0 V at once);
``autostart`` (default) does configure + activate at start-up.  Each accepted estimate (x1, x2,
x3: shape, finiteness, plausibility, stamp checks) gives one
:func:`~circhyd_ros.core.control.step.control_step` on the reference, joined where the joint is
at the first estimate and after a fault (:class:`~circhyd_ros.core.reference.JoinedReference`).
An estimate watchdog nulls the valve when estimates stop; after a fault the law re-engages over
``resume_ramp_time`` from its last healthy checkpoint (:mod:`~circhyd_ros.core.control.recovery`).
``law`` switches the law live; ``controller/reset`` resets it.  Lifecycle: docs/protocol.md;
rules and counters: docs/faults.md.
"""
from __future__ import annotations

import math

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..core.control.base import Controller
from ..core.control.recovery import FaultRecovery
from ..core.control.registry import make_controller
from ..core.control.step import control_step
from ..core.differentiators import StateEstimate
from ..core.params import ParameterError, ReferenceParameters, TimingParameters, ValveLimitParameters
from ..core.reference import JoinedReference
from . import cdr
from . import interfaces as names
from .health import (ERROR, WARN, LastExchange, LogsFinalCounters, NodeHealth, StampSequence, Watchdog,
                     accept_joint_state, matched, steady_clock, steady_ns)
from .lifecycle import refuse_invalid_transitions
from .node_params import NODE_PARAMETER_GROUPS, ControllerNodeParameters
from .parameters import NodeParameters
from .runtime import SPIN_SLICE, run_node, spin_for, use_realtime_priority

NODE_NAME = "controller"

#: Kinds of rejected estimate (``rejected.<reason>``).
REJECT_REASONS = ("malformed", "joint_missing", "arrays_mismatched", "non_finite", "implausible",
                  "stamp_implausible", "stamp_repeated", "stamp_backwards", "internal_error")
#: Other counted events.
EVENTS = ("samples_missed", "history_resets", "restarts", "law_non_finite", "null_commands", "resends_answered",
          "disarmed_commands")
#: A stuck state (every estimate rejected, or the law's command held at 0 V) this many samples long is an ERROR.
STUCK_SAMPLES = 100
#: The law's |command| (V) above which a published 0 V counts as held.
HELD_COMMAND_V = 1.0e-3


class TransitionFailed(RuntimeError):
    """A lifecycle transition of the node's own start-up (``autostart``) failed."""


class ControllerNode(LogsFinalCounters, LifecycleNode):
    """The controller node (see the module docstring); ``**kwargs`` go to Node.

    The parameters are declared (and validated) at construction, so that ``ros2 param`` works in
    every state; ``configure`` reads them."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **NodeParameters.NODE_OPTIONS, **kwargs)
        self._params = NodeParameters.of_node(self, NODE_PARAMETER_GROUPS[NODE_NAME])
        refuse_invalid_transitions(self)
        self.health: NodeHealth | None = None     # configured: the loop's entities exist
        self.active = False                       # controlling (else 0 V at every estimate)
        self.finalized = False
        if self._params.value(ControllerNodeParameters).autostart:
            for transition, trigger in (("configure", self.trigger_configure), ("activate", self.trigger_activate)):
                if trigger() != TransitionCallbackReturn.SUCCESS:
                    self.destroy_node()
                    raise TransitionFailed(f"{self.get_fully_qualified_name()}: autostart: {transition} failed "
                                           "(see the line above)")

    # -- lifecycle -------------------------------------------------------------------------
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Read the parameters, build the law, create the topics, the services and the timers."""
        try:
            self._configure()
        except Exception as exc:
            self.get_logger().error(f"configure failed: {type(exc).__name__}: {exc}")
            self._release()
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Arm: the reference restarts at the next estimate; the law's sample-to-sample memory is
        cleared (phi_hat and integral kept) and, if estimates came while disarmed (the joint was
        live, uncontrolled), its output ramps in over resume_ramp_time."""
        if self.updates:
            self.controller.reset_memory()
        self._origin_ns = None
        self._ramp_at_first = self._stamps.last_ns is not None and self._local.resume_ramp_time > 0.0
        self._last_exchange.clear()
        self.active = True
        self.get_logger().info(f"active: controlling with {self.law}")
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Disarm: 0 V at once, then at every estimate; the law's state is kept for the next activation."""
        self._disarm()
        self.get_logger().info("inactive (disarmed): 0 V on valve_command")
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        """Destroy what configure created (its counters are logged); back to unconfigured."""
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        """From any state: 0 V if it was controlling, then everything released (finalized)."""
        if self.active:
            self._disarm()
        self._release()
        self.finalized = True
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        """A transition raised: 0 V, everything released, back to unconfigured."""
        if self.active:
            self._disarm()
        self._release()
        return TransitionCallbackReturn.SUCCESS

    def _disarm(self) -> None:
        self.active = False
        self._ramp_from_ns = None
        self._last_exchange.clear()
        self._publish_command(0.0)

    def _configure(self) -> None:
        self._params.take_changes()             # read whole below
        value = self._params.value
        self._timing: TimingParameters = value(TimingParameters)
        self._local: ControllerNodeParameters = value(ControllerNodeParameters)
        self._valve_limit = value(ValveLimitParameters).valve_limit
        self._period_ns = names.period_ns(self._timing.sample_period)
        self._reference = JoinedReference.from_params(value(ReferenceParameters))     # joined where the joint is
        self.law = self._local.law
        self.controller = self._make(self.law)
        self.recovery = FaultRecovery(self.controller)     # the law's healthy checkpoint, restored after a fault
        self._origin_ns: int | None = None        # stamp of the first estimate since activation (reference t = 0)
        self._ramp_at_first = False               # ramp in from the first estimate after activation
        self._ramp_from_ns: int | None = None     # stamp of the first estimate after a watchdog trip
        self._last_command = 0.0
        self._last_exchange = LastExchange()        # the last estimate answered and its command
        self._rejected_run = 0                      # consecutive estimates rejected
        self._held_run = 0                          # consecutive commands held at 0 V while the law's is not
        self.updates = 0
        self.published = {names.REFERENCE: 0, names.CONTROLLER_DIAGNOSTICS: 0}
        self._stamps = StampSequence(self._period_ns, self._local.max_missed_samples)
        # The watchdog's time base: sim time under use_sim_time (lock-step), else the steady clock.
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.watchdog = Watchdog(self._local.estimate_timeout,
                                 self.clock_ns if self._sim_time else steady_ns)
        qos_options = QoSOverridingOptions.with_default_policies()
        self._command_pub = self.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS,
                                                  qos_overriding_options=qos_options)
        self.health = NodeHealth(self, input_name=names.JOINT_STATES, reasons=REJECT_REASONS, events=EVENTS,
                                 warn_events=("history_resets", "restarts", "law_non_finite"),
                                 period=self._local.diagnostics_period, sample_period=self._timing.sample_period,
                                 watchdog=self.watchdog, extra=self._diagnostic_values,
                                 conditions=self._stuck_conditions)
        self._reference_pub, self.reference_readers = names.MatchedReaders.publisher(
            self, JointState, names.REFERENCE, names.LOOP_QOS, qos_overriding_options=qos_options)
        self._diag_pub, self.diagnostic_readers = names.MatchedReaders.publisher(
            self, Float64MultiArray, names.CONTROLLER_DIAGNOSTICS, names.LOOP_QOS, qos_overriding_options=qos_options)
        self._sub = self.create_subscription(JointState, names.JOINT_STATES, self._on_state, names.LOOP_QOS,
                                             qos_overriding_options=qos_options, raw=True)
        self._reset_srv = self.create_service(Trigger, names.RESET_SERVICE, self._on_reset)
        self._codec = cdr.JointStateCodec([self._local.joint_name], cdr.ARRAYS)     # estimates and reference
        self._diag_codec = cdr.LabelledArrayCodec(names.DIAGNOSTIC_FIELDS)
        check = max(self._local.estimate_timeout / 2.0, 5.0e-4)
        self._watchdog_timer = self.create_timer(check, self._on_watchdog, clock=steady_clock())
        self._watchdog_timer.cancel()         # nothing to watch before the first estimate (waiting)
        use_realtime_priority(self, self._local.realtime_priority)
        self.get_logger().info(f"controller ready: law {self.law}, reference {value(ReferenceParameters).kind}, "
                               f"joint {self._local.joint_name!r}, valve limit {self._valve_limit:g} V "
                               "(inactive: 0 V until activated)")

    def _release(self) -> None:
        """Destroy the entities configure created, whichever exist (a failed configure: some)."""
        self.active = False
        if self.health is not None:
            self.get_logger().info(self.health.final_line())
            self.health.destroy()
            self.health = None
        for name, destroy in (("_watchdog_timer", self.destroy_timer), ("_reset_srv", self.destroy_service),
                              ("_sub", self.destroy_subscription), ("_diag_pub", self.destroy_publisher),
                              ("_reference_pub", self.destroy_publisher), ("_command_pub", self.destroy_publisher)):
            entity = self.__dict__.pop(name, None)
            if entity is not None:
                destroy(entity)

    @property
    def dropped(self) -> int:
        """Estimates dropped, all reasons."""
        return self.health.dropped

    @property
    def non_finite(self) -> int:
        """Non-finite commands of the law (replaced by 0 V)."""
        return self.health.events["law_non_finite"]

    def clock_ns(self) -> int:
        """The node's clock (sim time under use_sim_time), against which estimate stamps are checked."""
        return self.get_clock().now().nanoseconds

    def _diagnostic_values(self) -> dict[str, object]:
        return {"lifecycle_state": "active" if self.active else "inactive", "law": self.law,
                "commands": self.updates, "subscribers": matched(self._command_pub),
                "published.reference": self.published[names.REFERENCE],
                "published.diagnostics": self.published[names.CONTROLLER_DIAGNOSTICS],
                "last_command_v": self._last_command,
                "valve_limit_v": self._valve_limit, "time_base": "sim" if self._sim_time else "steady",
                "max_missed_samples": self._local.max_missed_samples,
                "recovering": self.recovery.recovering, "checkpoint_restores": self.recovery.restores,
                "rejoining": self._reference.blending, "rejoins": self._reference.joins}

    def _stuck_conditions(self) -> list[tuple[int, str]]:
        """A loop that runs but does not control: ERROR on /diagnostics (never OK); disarmed: WARN."""
        out = []
        if not self.active:
            out.append((WARN, f"inactive (disarmed): 0 V on {names.VALVE_COMMAND}; activate to control "
                              f"(ros2 lifecycle set {self.get_fully_qualified_name()} activate)"))
        if self._rejected_run > STUCK_SAMPLES:
            out.append((ERROR, f"stuck: the last {self._rejected_run} {names.JOINT_STATES} all rejected"))
        if self._held_run > STUCK_SAMPLES:
            out.append((ERROR, f"stuck: the law's command held at 0 V for the last {self._held_run} samples"))
        return out

    def _screen(self, values: list[float], stamp_ns: int) -> tuple[str, str] | None:
        """Plausibility of an estimate and of its stamp against the node's clock (rejected before the
        stamp sequence sees it, so an absurd stamp cannot become the last accepted one)."""
        why = self._local.implausibility(*values)
        if why is not None:
            return "implausible", why
        now_ns = self.clock_ns()
        if self._sim_time and now_ns == 0:
            return None                       # no /clock yet: nothing to compare with
        offset = (stamp_ns - now_ns) * 1e-9
        if abs(offset) > self._local.stamp_tolerance:
            return "stamp_implausible", (f"stamp {stamp_ns} ns is {offset:+.6g} s from the node's "
                                         f"{'sim' if self._sim_time else 'ROS'} clock (stamp_tolerance "
                                         f"{self._local.stamp_tolerance:g} s)")
        return None

    def connected(self) -> bool:
        """Whether a filter publishes joint_states to this controller."""
        return self._sub.get_publisher_count() > 0

    def subscribers(self) -> int:
        """Readers of valve_command."""
        return self._command_pub.get_subscription_count()

    def _make(self, law: str) -> Controller:
        group = self._params.value(NODE_PARAMETER_GROUPS[NODE_NAME][law])
        return make_controller(law, group, self._timing.sample_period, self._valve_limit)

    # -- parameters ----------------------------------------------------------------------
    def _apply_changes(self) -> None:
        changes = self._params.take_changes()
        if not changes:
            return
        self._last_exchange.clear()           # a re-send now gets the new parameters' answer
        for cls, group in changes.items():
            if cls is ReferenceParameters:
                self._reference = JoinedReference.from_params(group)
            elif cls is TimingParameters:
                self._timing = group
            elif cls is ControllerNodeParameters:
                self._local = group
                self._codec = cdr.JointStateCodec([group.joint_name], cdr.ARRAYS)
                self._stamps.max_missed = group.max_missed_samples
            elif cls is ValveLimitParameters:
                self._valve_limit = self.controller.valve_limit = group.valve_limit
        selection = changes.get(ControllerNodeParameters)
        if selection is not None and selection.law != self.law:
            self.get_logger().info(f"control law {self.law} -> {selection.law} (starts from its initial state)")
            self.law = selection.law
            self.controller = self._make(self.law)
            self.recovery.attach(self.controller)
            return
        active = changes.get(NODE_PARAMETER_GROUPS[NODE_NAME][self.law])
        if active is not None:
            self.controller.set_params(active)

    # -- loop ----------------------------------------------------------------------------
    def _publish_command(self, u: float) -> bytes:
        """Publish ``u`` (a control step's command, or 0 V); the serialized command."""
        self._last_command = u
        data = cdr.encode_float64(u)
        self._command_pub.publish(data)
        return data

    def _on_state(self, data: bytes) -> None:
        """A serialized joint_states message."""
        started = self.health.begin()
        self._rejected_run += 1               # until _handle accepts it
        try:
            self._handle(data)
        except Exception as exc:     # the last line of defence: null the valve, restart the law
            self.health.reject("internal_error", f"{type(exc).__name__}: {exc}; 0 V published, law reset",
                               level="error")
            self._last_exchange.clear()
            try:
                self.controller.reset()
                self.recovery.attach(self.controller)
            finally:
                self._publish_command(0.0)
        finally:
            self.health.end(started)

    def _handle(self, data: bytes) -> None:
        self._apply_changes()
        health = self.health
        if self._last_exchange.answered_again(data, self._command_pub, health):     # a re-send: the same answer
            return
        try:
            msg = self._codec.unpack(data)
        except cdr.MalformedMessage as exc:
            health.reject("malformed", f"not a JointState ({exc}): dropped")
            return
        accepted = accept_joint_state(msg, self._local.joint_name, names.JOINT_STATE_ARRAYS, "state", health,
                                      self._stamps, need=" (needs position, velocity and effort = x3)",
                                      screen=self._screen)
        if accepted is None:
            return
        self._rejected_run = 0
        (x1, x2, x3), stamp_ns, verdict, missed = accepted
        resumed = self.watchdog.feed(stamp_ns if self._sim_time else None)
        self._watchdog_timer.reset()          # (re)starts it: it fires only once estimates stop
        if verdict == "restart":
            health.event("restarts", detail=f"{names.JOINT_STATES}: stamps went back in time for more than "
                         f"{self._stamps.max_missed} estimates (source restarted): reference restarts, law reset")
            self._origin_ns = None
            self._ramp_from_ns = None             # a ramp of the old stamps' time line would hold 0 V
            self.controller.reset()
            self.recovery.attach(self.controller)
        if not self.active:                       # disarmed: every accepted estimate answered with 0 V
            self._last_exchange.remember(data, self._publish_command(0.0))
            health.event("disarmed_commands")
            return
        armed_now = self._origin_ns is None       # the first estimate since activation (or a restart)
        if armed_now:
            self._origin_ns = stamp_ns
            if self._ramp_at_first:
                self._ramp_from_ns, self._ramp_at_first = stamp_ns, False
        elif verdict == "jump" or resumed:
            why = (f"estimates resumed after the watchdog tripped ({self.watchdog.trips} trip(s))" if resumed
                   else f"{missed} samples missed (more than max_missed_samples = {self._stamps.max_missed})")
            health.event("history_resets", detail=f"{why}: law memory cleared, phi_hat and integral back to "
                         "their last healthy checkpoint", level="info")
            self.controller.reset_memory()
            self.recovery.fault()
        if resumed and self._local.resume_ramp_time > 0.0:
            self._ramp_from_ns = stamp_ns
        if missed:
            health.event("samples_missed", missed)
        t = round((stamp_ns - self._origin_ns) / self._period_ns) * self._timing.sample_period
        if armed_now or verdict == "jump" or resumed:     # join the joint where it is
            self._reference.join(t, x1)
        ref = self._reference.sample(t)
        scale = self._ramp_scale(stamp_ns) if self._ramp_from_ns is not None else 1.0
        sample = control_step(self.controller, StateEstimate(x1, x2, x3), ref, scale)
        if sample.law_non_finite:
            self.recovery.attach(self.controller)
            health.event("law_non_finite", detail=f"{self.law} produced a non-finite command "
                         f"{sample.output.command!r} from ({x1!r}, {x2!r}, {x3!r}): 0 V published, law reset",
                         level="error")
        self._last_exchange.remember(data, self._publish_command(sample.command))
        self.recovery.step(sample.output.error, abs(sample.output.unsaturated) >= self._valve_limit, missed)
        law_u = sample.output.command
        held = sample.command == 0.0 and math.isfinite(law_u) and abs(law_u) > HELD_COMMAND_V
        self._held_run = self._held_run + 1 if held else 0
        # Reference and diagnostics after the command (off the critical path), and only if read.
        if self.reference_readers:
            # effort: the reference acceleration in rad/s^2, not a torque
            self._reference_pub.publish(self._codec.pack(msg.sec, msg.nanosec, msg.frame_id,
                                                         (ref.angle, ref.velocity, ref.acceleration)))
            self.published[names.REFERENCE] += 1
        if self.diagnostic_readers:
            self._diag_pub.publish(self._diag_codec.pack(sample.diagnostics_row(msg.sec, msg.nanosec)))
            self.published[names.CONTROLLER_DIAGNOSTICS] += 1
        self.updates += 1

    def _ramp_scale(self, stamp_ns: int) -> float:
        """The factor on the law's output while re-engaging after a trip: (j + 1) / n for the j-th
        sample of the n in resume_ramp_time, then 1 (and the ramp ends)."""
        ramp = self._local.resume_ramp_time
        if stamp_ns < self._ramp_from_ns:
            self._ramp_from_ns = stamp_ns         # a stamp before the ramp's start: the ramp starts again there
        elapsed = (stamp_ns - self._ramp_from_ns) * 1e-9 + self._timing.sample_period
        scale = elapsed / ramp if ramp > 0.0 else 1.0
        if scale >= 1.0:
            self._ramp_from_ns = None
            return 1.0
        return max(scale, 0.0)

    def _on_watchdog(self) -> None:
        """The estimate watchdog (steady-clock timer): trip, and publish 0 V while tripped."""
        try:
            wd = self.watchdog
            if wd.check():
                self.health.log.error("watchdog", f"no valid {names.JOINT_STATES} for more than "
                                      f"{self._local.estimate_timeout:g} s: publishing 0 V until estimates "
                                      f"return ({wd.trips} trip(s) so far)")
            if wd.tripped:
                self._last_exchange.clear()
                self._publish_command(0.0)
                self.health.event("null_commands")
        except Exception as exc:     # pragma: no cover - defensive
            self.health.reject("internal_error", f"watchdog: {type(exc).__name__}: {exc}", level="error")

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.controller.reset()
        self.recovery.attach(self.controller)
        self._last_exchange.clear()
        response.success = True
        response.message = f"{self.law}: adaptation, integrators and filters reset to their initial state"
        self.get_logger().info(response.message)
        return response


def _spin_until_finalized(node: ControllerNode, executor) -> None:
    """Spin until Ctrl-C, or until a ``shutdown`` transition finalized the node (the process ends)."""
    context = node.context
    while context.ok() and not node.finalized:
        spin_for(executor, SPIN_SLICE)


def main(args=None) -> int:
    """Entry point of ``controller``."""
    return run_node(ControllerNode, args, startup_errors={ParameterError: 2, TransitionFailed: 1},
                    body=_spin_until_finalized)


if __name__ == "__main__":
    raise SystemExit(main())
