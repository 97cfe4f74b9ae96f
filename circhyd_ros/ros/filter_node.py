"""``angle_filter``: the "stable filter and differential" between the A/D reading and the controller.

Subscribes ``measured_joint_states`` and, for each accepted reading of ``joint_name``, publishes
``joint_states`` with the same stamp and joint name: position = x1 (rad), velocity = x2 (rad/s)
and **effort = x3, the acceleration estimate in rad/s^2 (not a torque)**, so that one stamp covers
all three; consumers that only read position and velocity are unaffected.

The loop's messages travel as serialized bytes (``raw=True``, encoded and decoded by
:mod:`.cdr`): on the wire they are ordinary JointState messages.

Bad input (each kind counted as ``rejected.<reason>`` on ``/diagnostics`` and in
:attr:`AngleFilter.health`, warnings throttled to one line per kind and second; a dropped
reading publishes nothing):

* bytes that are not a JointState: dropped (``malformed``);
* no ``joint_name`` in ``name``: dropped (``joint_missing``);
* ``position`` not one value per name, or ``velocity``/``effort`` neither empty nor one per name:
  dropped (``arrays_mismatched``);
* non-finite position: dropped (``non_finite``); a position outside [``position_min``,
  ``position_max``] (default the sensor's range, +-pi): dropped as implausible (``out_of_range``);
* the very bytes of the last accepted reading again (a re-send: the lock-step plant re-sends
  sample 0 until the loop answers it): the same estimate is published again, nothing is updated
  (``resends_answered``);
* another stamp within half a sample period of the last accepted one: dropped (``stamp_repeated``);
* stamp before the last accepted one: dropped (``stamp_backwards``), unless more than
  ``max_missed_samples`` consecutive readings are: the source restarted, the estimator is
  re-initialised from that reading (``reinit_restart``);
* a gap of up to ``max_missed_samples`` missed samples is bridged: the missed readings are
  interpolated linearly so that the estimator advances once per sample (``samples_filled``);
  a longer gap re-initialises the estimator (``reinit_gap``: angle from the reading, rates 0);
* an estimate that is not finite (a finite but absurd reading can overflow the filter) is not
  published; the estimator restarts from the next reading (``rejected.estimate_non_finite``);
* any exception in the handler is caught, counted (``internal_error``) and the estimator reset.

Nothing non-finite is ever published on ``joint_states``.
"""
from __future__ import annotations

import math

from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState

from ..core.differentiators import make_differentiator
from ..core.params import FilterParameters, TimingParameters
from . import cdr
from . import interfaces as names
from .health import LastExchange, LogsFinalCounters, NodeHealth, StampSequence, accept_joint_state, matched
from .node_params import NODE_PARAMETER_GROUPS, FilterNodeParameters
from .parameters import NodeParameters
from .runtime import run_node, use_realtime_priority

NODE_NAME = "angle_filter"

#: Kinds of rejected reading (``rejected.<reason>``).
REJECT_REASONS = ("malformed", "joint_missing", "arrays_mismatched", "non_finite", "out_of_range", "stamp_repeated",
                  "stamp_backwards", "estimate_non_finite", "internal_error")
#: Other counted events.
EVENTS = ("samples_filled", "reinit_gap", "reinit_restart", "resends_answered")


class AngleFilter(LogsFinalCounters, Node):
    """The angle filter / differentiator node (see the module docstring); ``**kwargs`` go to Node."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **NodeParameters.NODE_OPTIONS, **kwargs)
        self._params = NodeParameters.of_node(self, NODE_PARAMETER_GROUPS[NODE_NAME])
        self._timing: TimingParameters = self._params.value(TimingParameters)
        self._filter_params: FilterParameters = self._params.value(FilterParameters)
        self._local: FilterNodeParameters = self._params.value(FilterNodeParameters)
        self._estimator = make_differentiator(self._timing.sample_period, self._filter_params)
        self._stamps = StampSequence(names.period_ns(self._timing.sample_period), self._local.max_missed_samples)
        self._last_reading: float | None = None
        self._last_exchange = LastExchange()        # the last reading answered and its estimate
        self.updates = 0
        self.health = NodeHealth(self, input_name=names.MEASURED_JOINT_STATES, reasons=REJECT_REASONS,
                                 events=EVENTS, warn_events=("reinit_gap", "reinit_restart"),
                                 period=self._local.diagnostics_period, sample_period=self._timing.sample_period,
                                 extra=lambda: {"published": self.updates, "subscribers": matched(self._pub),
                                                "max_missed_samples": self._local.max_missed_samples})
        qos_options = QoSOverridingOptions.with_default_policies()
        self._pub = self.create_publisher(JointState, names.JOINT_STATES, names.LOOP_QOS,
                                          qos_overriding_options=qos_options)
        self._sub = self.create_subscription(JointState, names.MEASURED_JOINT_STATES, self._on_measurement,
                                             names.LOOP_QOS, qos_overriding_options=qos_options, raw=True)
        self._codecs(self._local.joint_name)
        use_realtime_priority(self, self._local.realtime_priority)
        self.get_logger().info(f"angle_filter ready: {self._filter_params.method} filter, joint "
                               f"{self._local.joint_name!r}")

    @property
    def dropped(self) -> int:
        """Readings dropped, all reasons."""
        return self.health.dropped

    def connected(self) -> bool:
        """Whether a plant publishes measurements to this filter."""
        return self._sub.get_publisher_count() > 0

    def subscribers(self) -> int:
        """Readers of joint_states."""
        return self._pub.get_subscription_count()

    def _codecs(self, joint: str) -> None:
        self._reading_codec = cdr.JointStateCodec([joint], ("position",))
        self._estimate_codec = cdr.JointStateCodec([joint], cdr.ARRAYS)

    def reset(self) -> None:
        """Forget the estimator state and the last stamp; the next reading initialises them."""
        self._estimator.reset()
        self._stamps.reset()
        self._last_reading = None
        self._last_exchange.clear()

    def _apply_changes(self) -> None:
        changes = self._params.take_changes()
        if changes:
            self._last_exchange.clear()       # a re-send now gets the new parameters' answer
        for cls, group in changes.items():
            if cls is FilterParameters:
                if group.method != self._filter_params.method:
                    self._estimator = make_differentiator(self._timing.sample_period, group)
                    self._last_reading = None
                    self.get_logger().info(f"filter method {self._filter_params.method} -> {group.method} "
                                           "(estimator restarts from the next reading)")
                else:
                    self._estimator.set_params(group)
                self._filter_params = group
            elif cls is TimingParameters:
                self._timing = group
            elif cls is FilterNodeParameters:
                self._local = group
                self._codecs(group.joint_name)
                self._stamps.max_missed = group.max_missed_samples

    def _on_measurement(self, data: bytes) -> None:
        """A serialized measured_joint_states message."""
        started = self.health.begin()
        try:
            self._handle(data)
        except Exception as exc:     # the last line of defence: never let a reading stop the node
            self.health.reject("internal_error", f"{type(exc).__name__}: {exc}; estimator reset", level="error")
            self.reset()
        finally:
            self.health.end(started)

    def _handle(self, data: bytes) -> None:
        self._apply_changes()
        health = self.health
        if self._last_exchange.answered_again(data, self._pub, health):     # a re-send: the same answer
            return
        try:
            msg = self._reading_codec.unpack(data)
        except cdr.MalformedMessage as exc:
            health.reject("malformed", f"not a JointState ({exc}): dropped")
            return
        local = self._local
        accepted = accept_joint_state(msg, local.joint_name, ("position",), "position", health, self._stamps,
                                      position_limits=(local.position_min, local.position_max))
        if accepted is None:
            return
        (y,), _, verdict, missed = accepted
        estimator = self._estimator
        if verdict == "restart":
            health.event("reinit_restart", detail=f"{names.MEASURED_JOINT_STATES}: stamps went back in time for "
                         f"more than {self._stamps.max_missed} readings (source restarted): estimator "
                         "re-initialised")
            estimator.reset()
        elif verdict == "jump":
            health.event("reinit_gap", detail=f"{names.MEASURED_JOINT_STATES}: {missed} samples missed (more "
                         f"than max_missed_samples = {self._stamps.max_missed}): estimator re-initialised")
            estimator.reset()
        elif verdict == "gap" and self._last_reading is not None:
            y0 = self._last_reading
            for j in range(1, missed + 1):             # bridge: one estimator step per missed sample
                estimator.update(y0 + (y - y0) * j / (missed + 1))
            health.event("samples_filled", missed)
        self._last_reading = y
        est = estimator.update(y)
        if not (math.isfinite(est.angle) and math.isfinite(est.velocity) and math.isfinite(est.acceleration)):
            health.reject("estimate_non_finite", f"estimate ({est.angle!r}, {est.velocity!r}, "
                          f"{est.acceleration!r}) from reading {y!r} is not finite: not published, estimator "
                          "restarts from the next reading", level="error")
            estimator.reset()
            self._last_reading = None
            return
        # x3 goes in effort: an acceleration in rad/s^2, not a torque.
        out = self._estimate_codec.pack(msg.sec, msg.nanosec, msg.frame_id, (est.angle, est.velocity, est.acceleration))
        self._pub.publish(out)
        self._last_exchange.remember(data, out)
        self.updates += 1


def main(args=None) -> int:
    """Entry point of ``angle_filter``."""
    return run_node(AngleFilter, args)


if __name__ == "__main__":
    raise SystemExit(main())
