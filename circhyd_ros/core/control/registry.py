"""The one table of control laws: every list of laws (the ``law`` parameter's choices, its
parameter groups, ``compare``, ``report``, the benchmarks, the tests) derives from :data:`LAWS`.

Adding a law: a module beside this one holding its parameter group and its
:class:`~.base.Controller` subclass, and one entry below (docs/architecture.md shows it).
"""
from __future__ import annotations

from ..params import ParameterGroup
from .afsmc import Afsmc
from .asmc import Asmc
from .base import Controller
from .pid import Pid
from .smc import Smc

#: Law name -> class, in the order of the paper's comparison (Sec. IV): PID, SMC, ASMC, AFSMC.
LAWS: dict[str, type[Controller]] = {cls.law: cls for cls in (Pid, Smc, Asmc, Afsmc)}


def law_class(law: str) -> type[Controller]:
    """The class of ``law``; ValueError naming the known laws otherwise."""
    try:
        return LAWS[law]
    except KeyError:
        raise ValueError(f"unknown controller law {law!r}; choose one of {', '.join(LAWS)}") from None


def parameter_groups() -> dict[str, type[ParameterGroup]]:
    """Each law's parameter group by law name (the ROS parameter prefix of the group)."""
    return {law: cls.parameter_class for law, cls in LAWS.items()}


def make_controller(law: str, params: ParameterGroup | None = None, sample_period: float = 1.0e-3,
                    valve_limit: float = 10.0) -> Controller:
    """A controller by law name (one of :data:`LAWS`)."""
    return law_class(law)(params, sample_period, valve_limit)
