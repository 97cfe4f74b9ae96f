"""``controller``: the control law (afsmc, asmc, smc, pid) between ``joint_states`` and ``valve_command``.

For each ``joint_states`` message (x1 = position, x2 = velocity, x3 = effort, see
:mod:`circhyd_ros.ros.interfaces`) it samples the reference at the **message stamp**, not the node
clock: t = k * sample_period with k = round((stamp - first stamp) / sample_period), which makes
lock-step runs deterministic and real-time runs follow the plant's sample grid.  It publishes

* ``valve_command`` (std_msgs/Float64, V): always finite and within ``plant.valve_limit``;
* ``reference`` (sensor_msgs/JointState, same stamp): position = theta_d (rad), velocity =
  dtheta_d/dt (rad/s), effort = d^2theta_d/dt^2 (rad/s^2, not a torque);
* ``controller/diagnostics`` (std_msgs/Float64MultiArray, labelled
  :data:`~circhyd_ros.ros.interfaces.DIAGNOSTIC_FIELDS`): stamp, u, unsaturated u, e1, s, ds/dt,
  phi_hat_1..3, k_fs, u_eq, u_ap.

``law`` switches the law live (the new law starts from its initial state); gain changes apply
from the next sample with the adaptive and integral state kept.  The ``controller/reset``
service (std_srvs/Trigger) resets adaptation, integrators and filters of the running law.

Bad input (counted as ``rejected.<reason>`` on ``/diagnostics`` and in
:attr:`ControllerNode.health`, warnings throttled to one line per kind and second).  A dropped
estimate publishes no command (in real time the plant holds its last command for that sample,
the watchdogs bound how long; in lock-step the plant waits ``lockstep_timeout``, then runs the
sample at null).  ``joint_states`` is taken, and ``valve_command``, ``reference`` and ``controller/diagnostics``
published, as serialized bytes (:mod:`.cdr`; ordinary messages on the wire):

* bytes that are not a JointState: dropped (``malformed``);
* no ``joint_name``: dropped (``joint_missing``); position, velocity and effort not one value per
  name: dropped (``arrays_mismatched``); a non-finite x1, x2 or x3: dropped (``non_finite``);
* the very bytes of the last estimate it answered again (a re-send: the lock-step plant re-sends
  sample 0 until the loop answers it): the same command is published again, nothing is updated
  (``resends_answered``);
* another stamp within half a sample period of the last accepted one: dropped (``stamp_repeated``); before
  it: dropped (``stamp_backwards``), unless more than ``max_missed_samples`` consecutive estimates
  are: the source restarted, so the reference restarts from that stamp and the law is reset
  completely, phi_hat included (``restarts``);
* a gap of up to ``max_missed_samples`` missed samples: the law steps once, as if consecutive, at
  the reference of the true stamp; a longer gap clears the law's sample-to-sample memory first
  (``history_resets``, see below); ``samples_missed`` counts the missed samples of both;
* the law's command not finite (an absurd but finite estimate can overflow it): 0 V is
  published, the law is reset completely (``law_non_finite``); any exception likewise
  (``rejected.internal_error``).  Every published command is finite and within ``valve_limit``.

Watchdog: a steady-clock timer (period ``estimate_timeout`` / 2, started by the first accepted
estimate and restarted by every one after it, so that it only fires when estimates stop, never on a
stream of them nor before the first) checks the age of the last accepted estimate; beyond
``estimate_timeout`` (default 5 ms) the controller publishes 0 V at once and at every further check
(``watchdog: tripped``, level ERROR, ``watchdog_trips``, ``null_commands``). The first accepted
estimate afterwards resumes control with
:meth:`~circhyd_ros.core.control.base.Controller.reset_memory`: the ds/dt backward difference and its
low-pass (sliding-mode laws), the PID integrator, derivative filter and previous error are cleared;
phi_hat (bounded by the projection (21)) and the reference time origin are kept, so theta_d
continues at the stamp. After a long outage the error can be large, so the command re-engages over
``resume_ramp_time`` (default 50 ms, 0 = off): the law's output scaled by (j + 1) / n on the j-th of
the n samples (by stamp), then unscaled; always within ``valve_limit``. Under ``use_sim_time``
(lock-step) the age is sim time now minus the stamp of the last accepted estimate (the stamps are
sim time, and ``/clock`` may step by several samples: plant_sim's ``clock_period``). Sim time
advances only when the plant does: the watchdog cannot fire while the plant waits for commands,
only if the plant advances without estimates (it then proceeds with null). The watchdog arms on
the first estimate (``waiting`` before: no command is published).
"""
from __future__ import annotations

from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..core.control.base import Controller
from ..core.control.registry import make_controller
from ..core.control.step import control_step
from ..core.differentiators import StateEstimate
from ..core.params import ReferenceParameters, TimingParameters, ValveLimitParameters
from ..core.reference import trajectory_from_params
from . import cdr
from . import interfaces as names
from .health import (LastExchange, LogsFinalCounters, NodeHealth, StampSequence, Watchdog, accept_joint_state,
                     matched, steady_clock, steady_ns)
from .node_params import NODE_PARAMETER_GROUPS, ControllerNodeParameters
from .parameters import NodeParameters
from .runtime import run_node, use_realtime_priority

NODE_NAME = "controller"

#: Kinds of rejected estimate (``rejected.<reason>``).
REJECT_REASONS = ("malformed", "joint_missing", "arrays_mismatched", "non_finite", "stamp_repeated", "stamp_backwards",
                  "internal_error")
#: Other counted events.
EVENTS = ("samples_missed", "history_resets", "restarts", "law_non_finite", "null_commands", "resends_answered")


class ControllerNode(LogsFinalCounters, Node):
    """The controller node (see the module docstring); ``**kwargs`` go to Node."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **NodeParameters.NODE_OPTIONS, **kwargs)
        self._params = NodeParameters.of_node(self, NODE_PARAMETER_GROUPS[NODE_NAME])
        value = self._params.value
        self._timing: TimingParameters = value(TimingParameters)
        self._local: ControllerNodeParameters = value(ControllerNodeParameters)
        self._valve_limit = value(ValveLimitParameters).valve_limit
        self._period_ns = names.period_ns(self._timing.sample_period)
        self._trajectory = trajectory_from_params(value(ReferenceParameters))
        self.law = self._local.law
        self.controller = self._make(self.law)
        self._origin_ns: int | None = None
        self._ramp_from_ns: int | None = None     # stamp of the first estimate after a watchdog trip
        self._last_command = 0.0
        self._last_exchange = LastExchange()        # the last estimate answered and its command
        self.updates = 0
        self.published = {names.REFERENCE: 0, names.CONTROLLER_DIAGNOSTICS: 0}
        self._stamps = StampSequence(self._period_ns, self._local.max_missed_samples)
        # The watchdog's time base: sim time under use_sim_time (lock-step), else the steady clock.
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self.watchdog = Watchdog(self._local.estimate_timeout,
                                 self._sim_now_ns if self._sim_time else steady_ns)
        self.health = NodeHealth(self, input_name=names.JOINT_STATES, reasons=REJECT_REASONS, events=EVENTS,
                                 warn_events=("history_resets", "restarts", "law_non_finite"),
                                 period=self._local.diagnostics_period, sample_period=self._timing.sample_period,
                                 watchdog=self.watchdog, extra=self._diagnostic_values)

        qos_options = QoSOverridingOptions.with_default_policies()
        self._command_pub = self.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS,
                                                  qos_overriding_options=qos_options)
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
                               f"joint {self._local.joint_name!r}, valve limit {self._valve_limit:g} V")

    @property
    def dropped(self) -> int:
        """Estimates dropped, all reasons."""
        return self.health.dropped

    @property
    def non_finite(self) -> int:
        """Non-finite commands of the law (replaced by 0 V)."""
        return self.health.events["law_non_finite"]

    def _sim_now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _diagnostic_values(self) -> dict[str, object]:
        return {"law": self.law, "commands": self.updates, "subscribers": matched(self._command_pub),
                "published.reference": self.published[names.REFERENCE],
                "published.diagnostics": self.published[names.CONTROLLER_DIAGNOSTICS],
                "last_command_v": self._last_command,
                "valve_limit_v": self._valve_limit, "time_base": "sim" if self._sim_time else "steady",
                "max_missed_samples": self._local.max_missed_samples}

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
                self._trajectory = trajectory_from_params(group)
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
        try:
            self._handle(data)
        except Exception as exc:     # the last line of defence: null the valve, restart the law
            self.health.reject("internal_error", f"{type(exc).__name__}: {exc}; 0 V published, law reset",
                               level="error")
            self._last_exchange.clear()
            try:
                self.controller.reset()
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
                                      self._stamps, need=" (needs position, velocity and effort = x3)")
        if accepted is None:
            return
        (x1, x2, x3), stamp_ns, verdict, missed = accepted
        resumed = self.watchdog.feed(stamp_ns if self._sim_time else None)
        self._watchdog_timer.reset()          # (re)starts it: it fires only once estimates stop
        if verdict == "first":
            self._origin_ns = stamp_ns
        elif verdict == "restart":
            health.event("restarts", detail=f"{names.JOINT_STATES}: stamps went back in time for more than "
                         f"{self._stamps.max_missed} estimates (source restarted): reference restarts, law reset")
            self._origin_ns = stamp_ns
            self.controller.reset()
        elif verdict == "jump" or resumed:
            why = (f"estimates resumed after the watchdog tripped ({self.watchdog.trips} trip(s))" if resumed
                   else f"{missed} samples missed (more than max_missed_samples = {self._stamps.max_missed})")
            health.event("history_resets", detail=f"{why}: law memory cleared (phi_hat kept)", level="info")
            self.controller.reset_memory()
            if resumed and self._local.resume_ramp_time > 0.0:
                self._ramp_from_ns = stamp_ns
        if missed:
            health.event("samples_missed", missed)
        k = round((stamp_ns - self._origin_ns) / self._period_ns)
        ref = self._trajectory.sample(k * self._timing.sample_period)
        scale = self._ramp_scale(stamp_ns) if self._ramp_from_ns is not None else 1.0
        sample = control_step(self.controller, StateEstimate(x1, x2, x3), ref, scale)
        if sample.law_non_finite:
            health.event("law_non_finite", detail=f"{self.law} produced a non-finite command "
                         f"{sample.output.command!r} from ({x1!r}, {x2!r}, {x3!r}): 0 V published, law reset",
                         level="error")
        self._last_exchange.remember(data, self._publish_command(sample.command))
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
        self._last_exchange.clear()
        response.success = True
        response.message = f"{self.law}: adaptation, integrators and filters reset to their initial state"
        self.get_logger().info(response.message)
        return response


def main(args=None) -> int:
    """Entry point of ``controller``."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
