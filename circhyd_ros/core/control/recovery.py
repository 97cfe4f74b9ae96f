"""Recovery after a fault: the law's long-term state rolled back to its last healthy checkpoint.

While estimates are stale, late or missing (a stalled filter, a load burst) the plant does not
get the commands the law computes, and when they return the error is large: (19) and the
integral of e1 then learn from samples far from the sliding surface that (9) does not describe,
phi_hat is driven to its projection bounds (21) and the loop stays degraded after the fault.
:class:`FaultRecovery` keeps a checkpoint of :meth:`~.base.Controller.long_term_state` followed
by ``window`` clean samples (no fault, no missed sample, command not saturated).  When the
controller node reports a fault (estimates resume after its watchdog tripped, or a jump of more
missed samples than it bridges) it restores the checkpoint and holds it (adaptation and integral
frozen) until |e1| stayed below ``settled_error`` for ``settled_samples``, at most ``timeout``
samples.
"""
from __future__ import annotations

import math

from .base import Controller

#: Clean samples that must follow a snapshot before it becomes the checkpoint (0.5 s at 1 kHz).
DEFAULT_WINDOW = 500
#: Recovery ends once |e1| stayed below this (rad, 0.5 deg) ...
SETTLED_ERROR = 0.5 * math.pi / 180.0
#: ... for this many samples, or after ``DEFAULT_TIMEOUT`` samples (2 s) whatever the error.
SETTLED_SAMPLES = 50
DEFAULT_TIMEOUT = 2000


class FaultRecovery:
    """The healthy checkpoint of one law (see the module docstring)."""

    def __init__(self, controller: Controller, window: int = DEFAULT_WINDOW, settled_error: float = SETTLED_ERROR,
                 settled_samples: int = SETTLED_SAMPLES, timeout: int = DEFAULT_TIMEOUT):
        self.window, self.settled_error = int(window), float(settled_error)
        self.settled_samples, self.timeout = int(settled_samples), int(timeout)
        self.restores = 0
        self.attach(controller)

    def attach(self, controller: Controller) -> None:
        """A new (or reset) law: its initial state is the first checkpoint."""
        self.controller = controller
        self.checkpoint = controller.long_term_state()
        self._pending: dict[str, object] | None = None
        self._clean = 0
        self.recovering = False
        self._recovery_samples = self._settled = 0

    def step(self, error: float, saturated: bool, missed: int = 0) -> None:
        """After a control step: its e1 (rad), whether the command hit the valve limit, and the
        samples bridged before it."""
        if self.recovering:
            self.controller.restore_long_term_state(self.checkpoint)     # frozen while recovering
            self._recovery_samples += 1
            self._settled = self._settled + 1 if abs(error) < self.settled_error else 0
            if self._settled >= self.settled_samples or self._recovery_samples >= self.timeout:
                self.recovering = False
            return
        if saturated or missed:
            self._pending, self._clean = None, 0
            return
        if self._pending is None:
            self._pending = self.controller.long_term_state()
        self._clean += 1
        if self._clean >= self.window:
            self.checkpoint, self._pending, self._clean = self._pending, None, 0

    def fault(self) -> None:
        """A fault ended: the law back to the checkpoint, held there until the error settled."""
        self.controller.restore_long_term_state(self.checkpoint)
        self._pending, self._clean = None, 0
        self.recovering = True
        self._recovery_samples = self._settled = 0
        self.restores += 1
