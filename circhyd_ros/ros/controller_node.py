"""``controller``: the control law (afsmc, asmc, smc, pid) between ``joint_states`` and ``valve_command``.

For each ``joint_states`` message (x1 = position, x2 = velocity, x3 = effort, see
:mod:`circhyd_ros.ros.interfaces`) it samples the reference at the **message stamp**, not the node
clock: t = k * sample_period with k = round((stamp - first stamp) / sample_period), which makes
lock-step runs deterministic and real-time runs follow the plant's sample grid.  It publishes

* ``valve_command`` (std_msgs/Float64, V): always finite and within ``valve_limit``;
* ``reference`` (sensor_msgs/JointState, same stamp): position = theta_d (rad), velocity =
  dtheta_d/dt (rad/s), effort = d^2theta_d/dt^2 (rad/s^2, not a torque);
* ``controller/diagnostics`` (std_msgs/Float64MultiArray, labelled
  :data:`~circhyd_ros.ros.interfaces.DIAGNOSTIC_FIELDS`): stamp, u, unsaturated u, e1, s, ds/dt,
  phi_hat_1..3, k_fs, u_eq, u_ap.

``law`` switches the law live (the new law starts from its initial state); gain changes apply
from the next sample with the adaptive and integral state kept.  The ``controller/reset``
service (std_srvs/Trigger) resets adaptation, integrators and filters of the running law.
"""
from __future__ import annotations

import math

from rclpy.node import Node
from rclpy.qos_overriding_options import QoSOverridingOptions
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger

from ..core.controllers import Controller, make_controller
from ..core.differentiators import StateEstimate
from ..core.params import NODE_PARAMETER_GROUPS, ReferenceParameters, TimingParameters
from ..core.reference import trajectory_from_params
from . import interfaces as names
from .node_parameters import ROS_NODE_PARAMETER_GROUPS, ControllerNodeParameters
from .parameters import NodeParameters
from .runtime import run_node

NODE_NAME = "controller"


class ControllerNode(Node):
    """The controller node (see the module docstring); ``**kwargs`` go to Node."""

    def __init__(self, *, node_name: str = NODE_NAME, **kwargs):
        super().__init__(node_name, **kwargs)
        try:
            self._params = NodeParameters(self, ROS_NODE_PARAMETER_GROUPS[NODE_NAME])
        except Exception:
            self.destroy_node()          # a bad override: leave no half-built node behind
            raise
        value = self._params.value
        self._timing: TimingParameters = value(TimingParameters)
        self._local: ControllerNodeParameters = value(ControllerNodeParameters)
        self._period_ns = names.period_ns(self._timing.sample_period)
        self._trajectory = trajectory_from_params(value(ReferenceParameters))
        self.law = self._local.law
        self.controller = self._make(self.law)
        self._origin_ns: int | None = None
        self._last_command = 0.0
        self.dropped = 0
        self.non_finite = 0
        self.updates = 0

        qos_options = QoSOverridingOptions.with_default_policies()
        self._command_pub = self.create_publisher(Float64, names.VALVE_COMMAND, names.LOOP_QOS,
                                                  qos_overriding_options=qos_options)
        self._reference_pub = self.create_publisher(JointState, names.REFERENCE, names.LOOP_QOS)
        self._diag_pub = self.create_publisher(Float64MultiArray, names.CONTROLLER_DIAGNOSTICS, names.LOOP_QOS)
        self._sub = self.create_subscription(JointState, names.JOINT_STATES, self._on_state, names.LOOP_QOS,
                                             qos_overriding_options=qos_options)
        self._reset_srv = self.create_service(Trigger, names.RESET_SERVICE, self._on_reset)
        self._command_msg = Float64()
        self._reference_msg = JointState(name=[self._local.joint_name])
        self._diag_msg = names.labelled_message(names.DIAGNOSTIC_FIELDS)
        self.get_logger().info(f"controller ready: law {self.law}, reference {value(ReferenceParameters).kind}, "
                               f"joint {self._local.joint_name!r}, valve limit {self._local.valve_limit:g} V")

    def connected(self) -> bool:
        """Whether a filter publishes joint_states to this controller."""
        return self._sub.get_publisher_count() > 0

    def subscribers(self) -> int:
        """Readers of valve_command."""
        return self._command_pub.get_subscription_count()

    def _make(self, law: str) -> Controller:
        group = self._params.value(NODE_PARAMETER_GROUPS[NODE_NAME][law])
        return make_controller(law, group, self._timing.sample_period, self._local.valve_limit)

    # -- parameters ----------------------------------------------------------------------
    def _apply_changes(self) -> None:
        changes = self._params.take_changes()
        if not changes:
            return
        for cls, group in changes.items():
            if cls is ReferenceParameters:
                self._trajectory = trajectory_from_params(group)
            elif cls is TimingParameters:
                self._timing = group
            elif cls is ControllerNodeParameters:
                self._local = group
                self._reference_msg.name = [group.joint_name]
                self.controller.valve_limit = group.valve_limit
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
    def _drop(self, why: str) -> None:
        self.dropped += 1
        self.get_logger().warning(f"dropped joint_states message: {why} ({self.dropped} dropped so far)",
                                  throttle_duration_sec=1.0)

    def _on_state(self, msg: JointState) -> None:
        self._apply_changes()
        joint = self._local.joint_name
        i = names.joint_index(msg.name, joint)
        if i is None:
            self._drop(f"no joint {joint!r} in {list(msg.name)!r}")
            return
        if len(msg.position) <= i or len(msg.velocity) <= i or len(msg.effort) <= i:
            self._drop(f"joint {joint!r} needs position, velocity and effort (x3)")
            return
        x1, x2, x3 = msg.position[i], msg.velocity[i], msg.effort[i]
        if not (math.isfinite(x1) and math.isfinite(x2) and math.isfinite(x3)):
            self._drop(f"non-finite state ({x1!r}, {x2!r}, {x3!r})")
            return
        stamp_ns = names.stamp_to_ns(msg.header.stamp)
        if self._origin_ns is None or stamp_ns < self._origin_ns:
            if self._origin_ns is not None:
                self.get_logger().info("joint_states stamp went back in time: reference restarts, law reset")
                self.controller.reset()
            self._origin_ns = stamp_ns
        k = round((stamp_ns - self._origin_ns) / self._period_ns)
        ref = self._trajectory.sample(k * self._timing.sample_period)
        out = self.controller.update(StateEstimate(x1, x2, x3), ref)
        u = out.command
        if not math.isfinite(u):
            self.non_finite += 1
            self.get_logger().error(f"{self.law} produced a non-finite command {u!r}; holding "
                                    f"{self._last_command:g} V ({self.non_finite} so far)",
                                    throttle_duration_sec=1.0)
            u = self._last_command
        limit = self._local.valve_limit
        u = min(max(u, -limit), limit)
        self._last_command = u
        self._command_msg.data = u
        self._command_pub.publish(self._command_msg)
        # Reference and diagnostics after the command (off the critical path), and only if read.
        if self._reference_pub.get_subscription_count():
            rmsg = self._reference_msg
            rmsg.header = msg.header
            rmsg.position = [ref.angle]
            rmsg.velocity = [ref.velocity]
            rmsg.effort = [ref.acceleration]     # rad/s^2, not a torque
            self._reference_pub.publish(rmsg)
        if self._diag_pub.get_subscription_count():
            stamp = msg.header.stamp
            self._diag_pub.publish(names.fill(self._diag_msg, (
                stamp.sec, stamp.nanosec, u, out.unsaturated, out.error, out.sliding_surface,
                out.sliding_surface_rate, out.phi_hat[0], out.phi_hat[1], out.phi_hat[2], out.proportional_gain,
                out.equivalent, out.approaching, ref.angle, ref.velocity, ref.acceleration, ref.jerk)))
        self.updates += 1

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.controller.reset()
        response.success = True
        response.message = f"{self.law}: adaptation, integrators and filters reset to their initial state"
        self.get_logger().info(response.message)
        return response


def main(args=None) -> int:
    """Entry point of ``controller``."""
    return run_node(ControllerNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
