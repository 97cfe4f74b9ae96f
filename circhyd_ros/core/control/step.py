"""The control step, written once: estimate -> law -> non-finite guard and clamp -> diagnostics row.

:func:`control_step` is what :func:`~circhyd_ros.core.closed_loop.simulate`, the controller node
and ``reevaluate`` run at every sample; the estimate x1, x2, x3 is the angle filter's (the
angle_filter node's message, or :func:`~circhyd_ros.core.differentiators.make_differentiator`'s
``update`` of the A/D reading in simulate and reevaluate).  The row it builds is the layout of
``controller/diagnostics`` (:data:`DIAGNOSTIC_FIELDS`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..differentiators import StateEstimate
from ..reference import ReferenceSample
from .base import ControlOutput, Controller, clamp

#: Elements of a diagnostics row (``controller/diagnostics``): the stamp of the sample answered,
#: the command sent, the rest of the :class:`ControlOutput` (V, rad, rad/s^2, rad/s^3,
#: phi_hat_1..3, V*s^2/rad, V, V) and the reference used (rad, rad/s, rad/s^2, rad/s^3).
DIAGNOSTIC_FIELDS = ("stamp_sec", "stamp_nanosec", "command", "unsaturated", "error", "sliding_surface",
                     "sliding_surface_rate", "phi_hat_1", "phi_hat_2", "phi_hat_3", "proportional_gain",
                     "equivalent", "approaching", "reference", "reference_velocity", "reference_acceleration",
                     "reference_jerk")


@dataclass(frozen=True)
class ControlSample:
    """One control step: the command to send and what produced it."""

    command: float              # finite and within the controller's valve_limit (plant.valve_limit)
    output: ControlOutput       # the law's own output (its command may be non-finite)
    reference: ReferenceSample
    law_non_finite: bool        # the law's command was not finite: 0 V instead, the law was reset

    def diagnostics_row(self, stamp_sec: float, stamp_nanosec: float) -> tuple[float, ...]:
        """The values of :data:`DIAGNOSTIC_FIELDS` for this sample."""
        out, ref = self.output, self.reference
        return (float(stamp_sec), float(stamp_nanosec), self.command, out.unsaturated, out.error,
                out.sliding_surface, out.sliding_surface_rate, out.phi_hat[0], out.phi_hat[1], out.phi_hat[2],
                out.proportional_gain, out.equivalent, out.approaching, ref.angle, ref.velocity,
                ref.acceleration, ref.jerk)


def control_step(controller: Controller, estimate: StateEstimate, reference: ReferenceSample,
                 scale: float = 1.0) -> ControlSample:
    """Run the law once on ``estimate`` and ``reference``; the command to send.

    A non-finite command of the law (an absurd but finite estimate can overflow it) becomes 0 V
    and the law is reset completely (``law_non_finite``).  ``scale`` (0 to 1) multiplies the
    command: the controller node's re-engagement ramp after its watchdog tripped.  The result is
    clamped to ``controller.valve_limit``.
    """
    out = controller.update(estimate, reference)
    u = out.command
    non_finite = not math.isfinite(u)
    if non_finite:
        controller.reset()
        u = 0.0
    if scale != 1.0:
        u *= scale
    return ControlSample(clamp(u, controller.valve_limit), out, reference, non_finite)
