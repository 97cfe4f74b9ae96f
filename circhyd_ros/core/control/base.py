"""The interface every control law implements: one ``update`` per sample.

``update(estimate, reference)`` takes x1, x2, x3 (:class:`StateEstimate`) and theta_d with three
derivatives (:class:`ReferenceSample`) and returns a :class:`ControlOutput`.  A law is a
:class:`Controller` subclass naming its ``law`` and its ``parameter_class`` (a frozen
:class:`~circhyd_ros.core.params.ParameterGroup`), listed once in :mod:`.registry`.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from ..differentiators import StateEstimate
from ..params import ParameterGroup
from ..reference import ReferenceSample


@dataclass(frozen=True)
class ControlOutput:
    """One control step: the valve command and what produced it."""

    command: float                 # u sent to the valve, within the limits (V)
    unsaturated: float             # u before the output clamp (V)
    error: float                   # e1 = theta_d - x1 (rad)
    sliding_surface: float         # s of (11)
    sliding_surface_rate: float    # ds/dt estimate (fuzzy input)
    phi_hat: tuple[float, float, float]
    proportional_gain: float       # k_fs of (22) (or the fixed k_s)
    equivalent: float              # u_eq of (14)
    approaching: float             # u_ap of (15)/(23)


def saturation(x: float) -> float:
    """sat of (24) for an already scaled argument s / sigma."""
    return x if -1.0 <= x <= 1.0 else math.copysign(1.0, x)


def clamp(u: float, limit: float) -> float:
    """``u`` within [-limit, limit]: the valve input saturation ``plant.valve_limit``."""
    return min(max(u, -limit), limit)


class Controller(ABC):
    """Common interface; subclasses name their law, a one-line summary and their parameter class."""

    law: ClassVar[str]
    summary: ClassVar[str]
    parameter_class: ClassVar[type[ParameterGroup]]

    def __init__(self, params: ParameterGroup | None = None, sample_period: float = 1.0e-3,
                 valve_limit: float = 10.0):
        if not sample_period > 0.0:
            raise ValueError(f"sample_period must be positive (got {sample_period!r})")
        if not valve_limit > 0.0:
            raise ValueError(f"valve_limit must be positive (got {valve_limit!r})")
        self.sample_period = float(sample_period)
        self.valve_limit = float(valve_limit)
        self._params = (params or self.parameter_class()).validated()
        self.reset()

    @property
    def params(self):
        return self._params

    def set_params(self, params: ParameterGroup) -> None:
        """New gains from the next step on; the adaptive and integral state carries over."""
        if not isinstance(params, self.parameter_class):
            raise TypeError(f"{self.law} takes {self.parameter_class.__name__}, not {type(params).__name__}")
        self._params = params.validated()

    @abstractmethod
    def reset(self) -> None:
        """Back to the initial state: estimates phi_hat(0), integrators and filters cleared."""

    def reset_memory(self) -> None:
        """Forget what was built from past samples and would be stale after a gap in the input.

        The ROS controller calls it when estimates resume after its watchdog tripped, or after a
        gap of more missed samples than it bridges.  Laws without a narrower rule reset fully.
        """
        self.reset()

    @abstractmethod
    def update(self, estimate: StateEstimate, reference: ReferenceSample) -> ControlOutput:
        """One control step."""

    def _clamp(self, u: float) -> float:
        return clamp(u, self.valve_limit)
