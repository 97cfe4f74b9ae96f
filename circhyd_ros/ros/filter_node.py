"""``angle_filter``: the "stable filter and differential" between the A/D reading and the controller.

Subscribes ``measured_joint_states`` and, for each reading of ``joint_name``, publishes
``joint_states`` with the same stamp and joint name: position = x1 (rad), velocity = x2 (rad/s)
and **effort = x3, the acceleration estimate in rad/s^2 (not a torque)**, so that one stamp covers
all three; consumers that only read position and velocity are unaffected.

Malformed readings (joint missing, empty position, non-finite value) are dropped with a
throttled warning and counted in :attr:`AngleFilter.dropped`.  A stamp that goes back in time
(a restarted simulation) resets the estimator.
"""
from __future__ import annotations

import math

from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState

from ..core.differentiators import make_differentiator
from ..core.params import FilterParameters, TimingParameters
from . import interfaces as names
from .node_parameters import ROS_NODE_PARAMETER_GROUPS, FilterNodeParameters
from .parameters import NodeParameters
from .runtime import run_node

NODE_NAME = "angle_filter"


class AngleFilter(Node):
    """The angle filter / differentiator node (see the module docstring); ``**kwargs`` go to Node."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        try:
            self._params = NodeParameters(self, ROS_NODE_PARAMETER_GROUPS[NODE_NAME])
        except Exception:
            self.destroy_node()          # a bad override: leave no half-built node behind
            raise
        self._timing: TimingParameters = self._params.value(TimingParameters)
        self._filter_params: FilterParameters = self._params.value(FilterParameters)
        self._local: FilterNodeParameters = self._params.value(FilterNodeParameters)
        self._estimator = make_differentiator(self._timing.sample_period, self._filter_params)
        self._last_stamp_ns: int | None = None
        self.dropped = 0
        self.updates = 0
        qos_options = QoSOverridingOptions.with_default_policies()
        self._pub = self.create_publisher(JointState, names.JOINT_STATES, names.LOOP_QOS,
                                          qos_overriding_options=qos_options)
        self._sub = self.create_subscription(JointState, names.MEASURED_JOINT_STATES, self._on_measurement,
                                             names.LOOP_QOS, qos_overriding_options=qos_options)
        self._out = JointState(name=[self._local.joint_name])
        self.get_logger().info(f"angle_filter ready: {self._filter_params.method} filter, joint "
                               f"{self._local.joint_name!r}")

    def connected(self) -> bool:
        """Whether a plant publishes measurements to this filter."""
        return self._sub.get_publisher_count() > 0

    def subscribers(self) -> int:
        """Readers of joint_states."""
        return self._pub.get_subscription_count()

    def reset(self) -> None:
        """Forget the estimator state; the next reading initialises it."""
        self._estimator.reset()
        self._last_stamp_ns = None

    def _apply_changes(self) -> None:
        for cls, group in self._params.take_changes().items():
            if cls is FilterParameters:
                if group.method != self._filter_params.method:
                    self._estimator = make_differentiator(self._timing.sample_period, group)
                    self.get_logger().info(f"filter method {self._filter_params.method} -> {group.method} "
                                           "(estimator restarts from the next reading)")
                else:
                    self._estimator.set_params(group)
                self._filter_params = group
            elif cls is TimingParameters:
                self._timing = group
            elif cls is FilterNodeParameters:
                self._local = group
                self._out.name = [group.joint_name]

    def _drop(self, why: str) -> None:
        self.dropped += 1
        self.get_logger().warning(f"dropped measured_joint_states message: {why} ({self.dropped} dropped so far)",
                                  throttle_duration_sec=1.0)

    def _on_measurement(self, msg: JointState) -> None:
        self._apply_changes()
        joint = self._local.joint_name
        i = names.joint_index(msg.name, joint)
        if i is None:
            self._drop(f"no joint {joint!r} in {list(msg.name)!r}")
            return
        if len(msg.position) <= i:
            self._drop(f"no position for joint {joint!r}")
            return
        y = msg.position[i]
        if not math.isfinite(y):
            self._drop(f"non-finite position {y!r}")
            return
        stamp_ns = names.stamp_to_ns(msg.header.stamp)
        if self._last_stamp_ns is not None and stamp_ns < self._last_stamp_ns:
            self.get_logger().info("measurement stamp went back in time: estimator reset")
            self._estimator.reset()
        self._last_stamp_ns = stamp_ns
        est = self._estimator.update(y)
        out = self._out
        out.header = msg.header
        out.position = [est.angle]
        out.velocity = [est.velocity]
        out.effort = [est.acceleration]      # x3: acceleration in rad/s^2, not a torque
        self._pub.publish(out)
        self.updates += 1


def main(args=None) -> int:
    """Entry point of ``angle_filter``."""
    return run_node(AngleFilter, args)


if __name__ == "__main__":
    raise SystemExit(main())
