"""Topic and service names, QoS profiles and message layouts of the circhyd_ros graph.

Every name is relative, so a namespace (``-r __ns:=/left_hip``) moves the whole graph; the only
absolute names are ``/clock``, which rclpy's time source reads, and ``/diagnostics``, where ROS
diagnostics aggregators look (each status is named after its node's fully qualified name).

=============================  ==================================  ======  =========================
name                           type                                rate    content
=============================  ==================================  ======  =========================
``measured_joint_states``      sensor_msgs/JointState              1 kHz   A/D angle reading (rad)
``joint_states``               sensor_msgs/JointState              1 kHz   x1 (position, rad), x2
                                                                           (velocity, rad/s), x3 in
                                                                           **effort** (rad/s^2)
``valve_command``              std_msgs/Float64                    1 kHz   valve input u (V)
``reference``                  sensor_msgs/JointState              1 kHz   theta_d (position), its
                                                                           rate (velocity), its
                                                                           acceleration (effort)
``controller/diagnostics``     std_msgs/Float64MultiArray          1 kHz   :data:`DIAGNOSTIC_FIELDS`
``plant/ground_truth``         std_msgs/Float64MultiArray          1 kHz   :data:`GROUND_TRUTH_FIELDS`
``/diagnostics``               diagnostic_msgs/DiagnosticArray     1 Hz    every node: loop rate,
                                                                           missed deadlines, rejected
                                                                           inputs, watchdog state
``/clock``                     rosgraph_msgs/Clock                 100 Hz  lock-step only; every
                                                                           plant_sim clock_period of
                                                                           sim time (10 ms)
``controller/reset``           std_srvs/Trigger (service)          --      reset adaptation
=============================  ==================================  ======  =========================

``plant/ground_truth``, ``reference`` and ``controller/diagnostics`` are published only while
someone subscribes (:class:`MatchedReaders`, kept by the publisher's matched events rather than
a graph query per sample), after the measurement or the command, so that they never delay the loop.

The acceleration estimate x3 travels in the ``effort`` field of ``joint_states`` (and the
reference acceleration in ``reference``): it is an acceleration in rad/s^2, **not a torque**.
Keeping x1, x2, x3 in one message gives them one stamp; standard consumers of ``joint_states``
read position and velocity as usual.

The 1 kHz topics are reliable, keep-last 10, volatile (:data:`LOOP_QOS`): measured here
(``benchmarks/bench_qos.py``, docs/benchmarks.md), reliable keep-last 10 lost nothing at 1 kHz while
reliable keep-last 1, best-effort keep-last 1 and best-effort keep-last 10 lost 0.54 %, 0.46 % and
2.36 % under load; a reliable reader costs nothing extra when nothing is lost.  Publishers accept
``qos_overrides`` parameters.
"""
from __future__ import annotations

import array
import math
from typing import Iterable, Sequence

from builtin_interfaces.msg import Time as TimeMsg
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from ..topics import (CLOCK, CONTROLLER_DIAGNOSTICS, DIAGNOSTIC_FIELDS, DIAGNOSTICS, GROUND_TRUTH,  # noqa: F401
                      GROUND_TRUTH_FIELDS, JOINT_STATES, LOOP_TOPICS, MEASURED_JOINT_STATES,
                      REFERENCE, RESET_SERVICE, VALVE_COMMAND)

#: Reliable keep-last 10, volatile: the profile of every 1 kHz topic.
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: /clock: keep-last 1, reliable (compatible with the time source's best-effort reader).
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)


class MatchedReaders:
    """How many subscriptions a publisher has matched, kept by its ``matched`` events.

    ``get_subscription_count()`` asks the middleware each time (about 5 us, 10-20 us on a cold
    cache): too much for a check per sample. :meth:`publisher` creates a publisher together with
    the readers count it keeps.
    """

    def __init__(self) -> None:
        self.count = 0
        self._publisher = None

    @classmethod
    def publisher(cls, node, msg_type, topic: str, qos, **kwargs) -> tuple[object, MatchedReaders]:
        """``node.create_publisher(msg_type, topic, qos, **kwargs)`` with its matched events
        counted; (the publisher, its readers), counted from its current count on."""
        readers = cls()
        pub = node.create_publisher(msg_type, topic, qos, event_callbacks=PublisherEventCallbacks(
            matched=readers._on_matched), **kwargs)
        readers._publisher = pub
        readers.refresh()
        return pub, readers

    def refresh(self) -> int:
        """Re-read the count from the middleware (e.g. before a run starts); the count."""
        if self._publisher is not None:
            self.count = self._publisher.get_subscription_count()
        return self.count

    def _on_matched(self, info) -> None:
        self.count = info.current_count

    def __bool__(self) -> bool:
        return self.count > 0


def labelled_layout(fields: Sequence[str]) -> MultiArrayLayout:
    """One dimension whose label lists the element names, comma-separated, in order."""
    return MultiArrayLayout(dim=[MultiArrayDimension(label=",".join(fields), size=len(fields),
                                                     stride=len(fields))], data_offset=0)


def labelled_message(fields: Sequence[str]) -> Float64MultiArray:
    """An empty Float64MultiArray with the :func:`labelled_layout` of ``fields``, to fill and reuse."""
    return Float64MultiArray(layout=labelled_layout(fields))


def fill(msg: Float64MultiArray, values: Iterable[float]) -> Float64MultiArray:
    """``msg`` with ``values`` as its data."""
    msg.data = array.array("d", values)
    return msg


def decode_labelled(msg: Float64MultiArray) -> dict[str, float]:
    """Element name -> value of a message built with :func:`labelled_layout`."""
    if not msg.layout.dim:
        raise ValueError("Float64MultiArray has no labelled dimension")
    names = msg.layout.dim[0].label.split(",")
    if len(names) != len(msg.data):
        raise ValueError(f"layout names {len(names)} elements but data has {len(msg.data)}")
    return dict(zip(names, (float(v) for v in msg.data)))


def stamp_to_ns(stamp: TimeMsg) -> int:
    """builtin_interfaces/Time as integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def ns_to_stamp(ns: int) -> TimeMsg:
    """Integer nanoseconds as builtin_interfaces/Time."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return TimeMsg(sec=sec, nanosec=nanosec)


def period_ns(seconds: float) -> int:
    """A sample period in integer nanoseconds."""
    return int(round(seconds * 1e9))


def joint_index(names: Sequence[str], joint: str) -> int | None:
    """Index of ``joint`` in a JointState ``name`` list, or None."""
    try:
        return list(names).index(joint)
    except ValueError:
        return None


def all_finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)


JOINT_STATE_ARRAYS = ("position", "velocity", "effort")


def array_mismatch(msg, required: Sequence[str]) -> str | None:
    """Why the arrays of the JointState ``msg`` do not fit its ``name`` list, or None.

    Each array named in ``required`` must hold one value per name; the others either none or one
    per name (the sensor_msgs/JointState convention).
    """
    n = len(msg.name)
    for field in JOINT_STATE_ARRAYS:
        size = len(getattr(msg, field))
        if size != n and (field in required or size != 0):
            return f"{n} names but {size} {field} values"
    return None
