"""Angle sensor and A/D converter of Sec. IV-A: seeded white noise, clipping, quantization."""
from __future__ import annotations

import math
import random

from .params import SensorParameters


class AngleSensor:
    """Reads the joint angle as the A/D card would: noise, range clipping, uniform quantization."""

    def __init__(self, params: SensorParameters | None = None):
        self._params = (params or SensorParameters()).validated()
        self._rng = random.Random(self._params.seed)
        self._configure()

    def _configure(self) -> None:
        p = self._params
        self.resolution = (p.range_max - p.range_min) / (2 ** p.adc_bits)
        self._levels = 2 ** p.adc_bits - 1

    @property
    def params(self) -> SensorParameters:
        return self._params

    def set_params(self, params: SensorParameters) -> None:
        """New resolution or noise from the next reading; a new seed restarts the noise sequence."""
        reseed = params.seed != self._params.seed
        self._params = params.validated()
        if reseed:
            self._rng = random.Random(params.seed)
        self._configure()

    def reset(self) -> None:
        """Restart the noise sequence from the seed."""
        self._rng = random.Random(self._params.seed)

    def read(self, angle: float) -> float:
        """The A/D reading of ``angle`` in radians: the centre of its quantization cell."""
        p = self._params
        noisy = angle + (self._rng.gauss(0.0, p.noise_std) if p.noise_std > 0.0 else 0.0)
        code = math.floor((noisy - p.range_min) / self.resolution)
        code = min(max(code, 0), self._levels)
        return p.range_min + (code + 0.5) * self.resolution
