"""The nonlinear plant stepped by the Numba kernel, sample by sample: for the plant node.

:class:`CompiledPlant` is :class:`~circhyd_ros.core.plant.NonlinearPlant` (same parameters,
state, reset and interface) whose :meth:`~CompiledPlant.step` and :meth:`~CompiledPlant.state`
run :func:`~.plant.plant_step` and the ground-truth kernel below instead of the Python closures:
the same RK4 sub-steps, stiffness re-stepping and input timing, equal to the scalar plant to the
bit (test/core/test_compiled_plant.py), in a few microseconds a sample instead of about thirty.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..plant import NonlinearPlant, PlantState
from .plant import derivatives, load_torque, plant_constants, plant_step, spool


@njit(cache=True)
def ground_truth(c, x, u, t):
    """(spool position, acceleration, load torque) at state x, input u, time t, as
    :meth:`NonlinearPlant.state` computes them."""
    xv = spool(c, x, u)
    acceleration = derivatives(c, x[0], x[1], x[2], x[3], xv, t)[1]
    return xv, acceleration, load_torque(c, x[0], x[1], t)


@njit(cache=True)
def step_with_truth(c, x, t, u, command, sample_period, substeps, delay):
    """:func:`plant_step` then :func:`ground_truth` at its end (input ``command``): one call a
    sample.  Returns (new time, spool position, acceleration, load torque)."""
    t = plant_step(c, x, t, u, command, sample_period, substeps, delay)
    xv, acceleration, torque = ground_truth(c, x, command, t)
    return t, xv, acceleration, torque


class CompiledPlant(NonlinearPlant):
    """:class:`NonlinearPlant` whose sample step and ground truth run compiled (see the module)."""

    def _compile(self) -> None:
        super()._compile()                      # reset() and pickling use the closures
        self._constants = plant_constants(self._params)

    def state(self) -> PlantState:
        x, u, t = self._x, self._u, self._t
        xv, acceleration, torque = ground_truth(self._constants, np.asarray(x, dtype=np.float64), u, t)
        return PlantState(t, x[0], x[1], acceleration, x[2], x[3], xv, torque, u)

    def step(self, command: float, delay: float | None = None) -> PlantState:
        """:meth:`NonlinearPlant.step`, compiled."""
        command = self._saturated(command)
        timing = self._timing
        x = np.array(self._x, dtype=np.float64)
        t, xv, acceleration, torque = step_with_truth(
            self._constants, x, self._t, self._u, command, timing.sample_period, self._params.substeps,
            timing.computation_delay if delay is None else float(delay))
        self._x = state = tuple(x.tolist())
        self._t, self._u = t, command
        return PlantState(t, state[0], state[1], acceleration, state[2], state[3], xv, torque, command)
