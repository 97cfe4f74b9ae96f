"""The control laws of Sec. III and the baselines of Sec. IV, one module each.

:mod:`.base` holds the interface (:class:`~.base.Controller`, :class:`~.base.ControlOutput`),
:mod:`.sliding_mode` the surface (11), equivalent control (14) and adaptive law (19)/(21) the
sliding-mode laws share, :mod:`.registry` the one table of laws (:data:`~.registry.LAWS`) and
:mod:`.step` the control step filter -> law -> clamp -> diagnostics row.
"""
