"""Numba-compiled closed loop: the scalar core's plant, sensor, filter and laws, for campaigns."""
