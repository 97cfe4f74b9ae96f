"""Shared fixtures of the pure-core tests."""
from __future__ import annotations

import pytest

from circhyd_ros.core.params import PlantParameters

# Table 2 of the paper, typed in again (SI units), plus the values the paper leaves out.
TABLE_2 = {
    "supply_pressure": 4.0e6,             # P_s, Pa
    "bulk_modulus": 7.45e8,               # beta_e, Pa
    "viscous_damping": 600.0,             # B_t, N/(m/s)
    "inertia": 0.06,                      # J_l, kg m^2
    "area_1": 0.24e-3,                    # A_1, m^2
    "area_2": 0.49e-3,                    # A_2, m^2
    "volume_1": 20.93e-6,                 # V_10, m^3
    "volume_2": 69.69e-6,                 # V_20, m^3
    "valve_gain": 1.26e-4,                # K_v, m/V
    "flow_gain": 0.342,                   # K_q0, m^2/s
    "flow_pressure_coefficient": 4.8e-12,  # K_c0, m^3/(Pa s)
}
NOT_IN_THE_PAPER = {
    "tank_pressure": 0.0,
    "curvature_radius": 0.0635,
    "oil_density": 850.0,
    "internal_leakage": 2.0e-14,
    "external_leakage": 1.0e-15,
    "orifice_transition_pressure": 1.0e4,
    "valve_limit": 10.0,
    "servo_valve_dynamics": False,
    "payload_mass_kg": 0.0,
    "payload_lever_arm": 0.2,
    "gravity": 9.81,
    "disturbance_torque": 0.0,
    "disturbance_amplitude": 0.0,
    "coulomb_friction": 0.0,
    "static_friction": 0.0,
    "end_stop_min": -1.0472,
    "end_stop_max": 1.0472,
    "end_stop_stiffness": 2.0e4,
    "end_stop_damping": 50.0,
    "substeps": 5,
}


def table2_plant(**overrides) -> PlantParameters:
    """Plant parameters of Table 2 written out explicitly (independent of the code defaults)."""
    values = {**TABLE_2, **NOT_IN_THE_PAPER, **overrides}
    return PlantParameters(**values).validated()


@pytest.fixture
def plant_params():
    """Factory: ``plant_params(**overrides)`` gives validated Table 2 plant parameters.

    Stateless, so hypothesis tests may use it despite its function scope.
    """
    return table2_plant


@pytest.fixture
def table2():
    """Table 2 of the paper as a dict of PlantParameters field values."""
    return dict(TABLE_2)
