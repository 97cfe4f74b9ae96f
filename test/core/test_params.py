"""Parameter specs, validation and updates (circhyd_ros.core.params)."""
from __future__ import annotations

import dataclasses
import math
import re

import pytest

from circhyd_ros.core.control.afsmc import AfsmcParameters
from circhyd_ros.core.control.asmc import AsmcParameters
from circhyd_ros.core.control.pid import PidParameters
from circhyd_ros.core.control.sliding_mode import AdaptiveParameters, SlidingModeParameters
from circhyd_ros.core.control.smc import SmcParameters
from circhyd_ros.core.params import (FilterParameters, ParameterError, ParameterGroup, PlantParameters,
                                     ReferenceParameters, SensorParameters, TimingParameters)
from circhyd_ros.ros.node_params import NODE_PARAMETER_GROUPS

GROUPS = sorted({cls for groups in NODE_PARAMETER_GROUPS.values() for cls in groups.values()}
                | {SlidingModeParameters, AdaptiveParameters}, key=lambda cls: cls.__name__)
SPECS = [(cls, spec) for cls in GROUPS for spec in cls.specs()]
NUMERIC = [(cls, s) for cls, s in SPECS if s.kind in (int, float)]
FLOATS = [(cls, s) for cls, s in SPECS if s.kind is float]


def ids(pairs):
    return [f"{cls.__name__}.{spec.name}" for cls, spec in pairs]


def test_the_groups_cover_every_node_and_law():
    assert set(NODE_PARAMETER_GROUPS) == {"plant_sim", "angle_filter", "controller"}
    assert {AfsmcParameters, AsmcParameters, SmcParameters, PidParameters} <= set(GROUPS)
    assert len(SPECS) > 80


@pytest.mark.parametrize("cls", GROUPS, ids=lambda c: c.__name__)
def test_specs_carry_name_description_unit_and_range(cls):
    fields = [f.name for f in dataclasses.fields(cls)]
    specs = cls.specs()
    assert [s.name for s in specs] == fields
    for spec in specs:
        assert isinstance(spec.description, str) and len(spec.description) >= 10, spec.name
        assert isinstance(spec.unit, str), spec.name
        assert spec.check(spec.default) is None, spec.name
        if spec.kind in (int, float):
            assert spec.low is not None and spec.high is not None, f"{spec.name} has no range"
            assert spec.low <= spec.default <= spec.high, spec.name
            assert spec.low < spec.high, spec.name
        if spec.kind is str and spec.choices is not None:
            assert spec.default in spec.choices, spec.name
        elif spec.kind is str:                      # a free-form name such as joint_name
            assert spec.default, spec.name


def test_units_follow_table_2():
    units = {s.name: s.unit for s in PlantParameters.specs()}
    assert units["supply_pressure"] == "Pa"
    assert units["bulk_modulus"] == "Pa"
    assert units["viscous_damping"] == "N/(m/s)"
    assert units["inertia"] == "kg*m^2"
    assert units["area_1"] == units["area_2"] == "m^2"
    assert units["volume_1"] == units["volume_2"] == "m^3"
    assert units["valve_gain"] == "m/V"
    assert units["flow_gain"] == "m^2/s"
    assert units["flow_pressure_coefficient"] == "m^3/(Pa*s)"
    assert {s.name: s.unit for s in TimingParameters.specs()}["sample_period"] == "s"


def test_plant_defaults_are_table_2(table2):
    """The physical plant defaults are the paper's Table 2 (not tunable gains)."""
    p = PlantParameters()
    for name, value in table2.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-12), name
    assert p.area_ratio == pytest.approx(0.49 / 0.24)
    assert TimingParameters().sample_period == pytest.approx(1.0e-3)   # Sec. IV-A: 1 ms


@pytest.mark.parametrize("cls", GROUPS, ids=lambda c: c.__name__)
def test_every_default_group_validates(cls):
    group = cls()
    assert group.problems() == []
    assert group.validated() is group


def _below(spec):
    if spec.kind is int:
        return spec.low - 1
    return spec.low - max(abs(spec.low), 1.0)


def _above(spec):
    if spec.kind is int:
        return spec.high + 1
    return spec.high + max(abs(spec.high), 1.0)


@pytest.mark.parametrize("cls, spec", NUMERIC, ids=ids(NUMERIC))
def test_out_of_range_is_rejected_naming_the_parameter(cls, spec):
    with pytest.raises(ParameterError, match=rf"^{re.escape(spec.name)} = .* is below its minimum"):
        cls().updated({spec.name: _below(spec)})
    with pytest.raises(ParameterError, match=rf"^{re.escape(spec.name)} = .* is above its maximum"):
        cls().updated({spec.name: _above(spec)})
    # The bounds themselves are inclusive (as ROS FloatingPointRange with no step).
    assert spec.check(spec.low) is None and spec.check(spec.high) is None


@pytest.mark.parametrize("cls, spec", FLOATS, ids=ids(FLOATS))
def test_nan_and_infinity_are_rejected(cls, spec):
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ParameterError, match=rf"^{re.escape(spec.name)} must be finite"):
            cls().updated({spec.name: bad})


@pytest.mark.parametrize("cls, spec", SPECS, ids=ids(SPECS))
def test_wrong_types_are_rejected(cls, spec):
    wrong = {float: ["1.0", None, True, [1.0]], int: [1.5, "3", True, None], bool: [1, 0, "true", None],
             str: [1, None, True], list: ["1.0", 1.0, [1.0, "x"], [1.0, math.nan], [True]]}[spec.kind]
    if spec.kind is str:
        wrong.append("no_such_choice" if spec.choices is not None else "")
    for value in wrong:
        with pytest.raises(ParameterError, match=rf"^{re.escape(spec.name)} must "):
            cls().updated({spec.name: value})


def test_unknown_name_is_rejected_naming_it():
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) c3 for SmcParameters"):
        SmcParameters().updated({"c3": 1.0})
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) bandwith_hz, typo for FilterParameters"):
        FilterParameters().updated({"typo": 1, "bandwith_hz": 2.0})


def test_every_problem_is_named_at_once():
    p = dataclasses.replace(PidParameters(), kp=-1.0, kd=math.nan)
    problems = p.problems()
    assert len(problems) == 2
    with pytest.raises(ParameterError, match=r"^kp = .*; kd must be finite"):
        p.validated()


# --- cross-field rules ---------------------------------------------------------------------
@pytest.mark.parametrize("cls", [AsmcParameters, AfsmcParameters, AdaptiveParameters])
@pytest.mark.parametrize("i, lo, hi", [(1, 1.0e-6, 2.0e-6), (2, 0.1, 0.5), (3, 1.0e-4, 1.0e-3)])
def test_phi_bounds_must_be_ordered(cls, i, lo, hi):
    ok = cls().updated({f"phi_{i}_min": lo, f"phi_{i}_max": hi, f"phi_{i}_initial": lo})
    assert (getattr(ok, f"phi_{i}_min"), getattr(ok, f"phi_{i}_max")) == (lo, hi)
    with pytest.raises(ParameterError, match=rf"phi_{i}_min \({hi:g}\) must not exceed phi_{i}_max \({lo:g}\)"):
        cls().updated({f"phi_{i}_min": hi, f"phi_{i}_max": lo, f"phi_{i}_initial": lo})


@pytest.mark.parametrize("i, lo, hi", [(1, 1.0e-6, 2.0e-6), (2, 0.1, 0.5), (3, 1.0e-4, 1.0e-3)])
def test_phi_initial_must_lie_within_the_projection_bounds(i, lo, hi):
    for x0 in (0.5 * lo, 2.0 * hi):
        with pytest.raises(ParameterError, match=rf"phi_{i}_initial .* must lie in \[phi_{i}_min, phi_{i}_max\]"):
            AfsmcParameters().updated({f"phi_{i}_min": lo, f"phi_{i}_max": hi, f"phi_{i}_initial": x0})
    for x0 in (lo, hi, 0.5 * (lo + hi)):
        AfsmcParameters().updated({f"phi_{i}_min": lo, f"phi_{i}_max": hi, f"phi_{i}_initial": x0})


def test_smc_has_no_projection_rule():
    """The fixed-phi SMC has no bounds, so any admissible phi is accepted."""
    assert SmcParameters().updated({"phi_3_initial": 9.6e-3}).phi_3_initial == 9.6e-3


def test_fuzzy_gain_range_must_be_ordered():
    AfsmcParameters().updated({"gain_min": 2.0e-4, "gain_max": 2.0e-4})
    with pytest.raises(ParameterError, match=r"gain_min \(0\.0003\) must not exceed gain_max \(0\.0001\)"):
        AfsmcParameters().updated({"gain_min": 3.0e-4, "gain_max": 1.0e-4})


def test_computation_delay_must_be_shorter_than_the_sample():
    TimingParameters(sample_period=1.0e-3, computation_delay=0.999e-3).validated()
    TimingParameters(sample_period=1.0e-3, computation_delay=0.0).validated()
    for delay in (1.0e-3, 2.0e-3):
        with pytest.raises(ParameterError, match="computation_delay must be shorter than sample_period"):
            TimingParameters(sample_period=1.0e-3, computation_delay=delay).validated()


def test_end_stops_must_keep_both_chamber_volumes_positive(plant_params):
    p = plant_params()
    # Chamber 2 empties at theta = V_20 / (A_2 R); the rule keeps the stop within 90 % of it.
    travel_2 = p.volume_2 / (p.area_2 * p.curvature_radius)
    travel_1 = -p.volume_1 / (p.area_1 * p.curvature_radius)
    small_v2 = 0.5 * p.end_stop_max * p.area_2 * p.curvature_radius   # empties at 0.5 * end_stop_max
    with pytest.raises(ParameterError, match=rf"end stops must keep both chamber volumes positive: need "
                       rf"end_stop_min > {0.9 * travel_1:.3f} rad and end_stop_max < "
                       rf"{0.9 * 0.5 * p.end_stop_max:.3f} rad"):
        plant_params(volume_2=small_v2)
    small_v1 = 0.5 * -p.end_stop_min * p.area_1 * p.curvature_radius
    with pytest.raises(ParameterError, match="end stops must keep both chamber volumes positive"):
        plant_params(volume_1=small_v1)
    # Just inside the 90 % limit is fine.
    plant_params(end_stop_max=min(1.3, 0.89 * travel_2))


def test_initial_angle_must_lie_between_the_end_stops(plant_params):
    with pytest.raises(ParameterError, match="initial_angle must lie between end_stop_min and end_stop_max"):
        plant_params(end_stop_max=0.5, initial_angle=0.6)
    with pytest.raises(ParameterError, match="initial_angle must lie between"):
        plant_params(end_stop_min=-0.5, initial_angle=-0.5)


def test_tank_pressure_must_be_below_supply(plant_params):
    with pytest.raises(ParameterError, match="tank_pressure must be below supply_pressure"):
        plant_params(supply_pressure=1.0e6, tank_pressure=1.0e6)


def test_sensor_range_and_sines_lengths():
    with pytest.raises(ParameterError, match="range_min must be below range_max"):
        SensorParameters(range_min=0.0, range_max=0.0).validated()
    with pytest.raises(ParameterError, match="sines_amplitudes_deg, sines_frequencies_hz and sines_phases"):
        ReferenceParameters().updated({"sines_amplitudes_deg": [1.0, 2.0, 3.0]})


# --- sum-of-sines lists: each element bounded like the single sine ------------------------------
def _scalar(name):
    return next(s for s in ReferenceParameters.specs() if s.name == name)


@pytest.mark.parametrize("name, values, index, relation, scalar", [
    ("sines_amplitudes_deg", [10.0, 1.0e300], 1, "above its maximum", "amplitude_deg"),
    ("sines_amplitudes_deg", [-1.0, 5.0], 0, "below its minimum", "amplitude_deg"),
    ("sines_frequencies_hz", [-5.0, 0.7], 0, "below its minimum", "frequency_hz"),
    ("sines_frequencies_hz", [0.2, 1.0e9], 1, "above its maximum", "frequency_hz"),
], ids=["amplitude_too_high", "amplitude_negative", "frequency_negative", "frequency_too_high"])
def test_sines_element_out_of_range_is_rejected_naming_the_element(name, values, index, relation, scalar):
    original = ReferenceParameters()
    with pytest.raises(ParameterError) as rejected:
        original.updated({name: values})
    bounds = _scalar(scalar)                      # the single sine's bounds, declared once
    bound = bounds.high if "above" in relation else bounds.low
    assert str(rejected.value) == (
        f"{name}[{index}] = {values[index]!r} is {relation} {bound!r} {bounds.unit} "
        f"(allowed for every element: {bounds.low!r} to {bounds.high!r} {bounds.unit})")
    spec = _scalar(name)
    assert (spec.low, spec.high, spec.unit) == (bounds.low, bounds.high, bounds.unit)
    assert original == ReferenceParameters()


def test_sines_elements_at_and_inside_the_scalar_bounds_are_accepted():
    amp, freq = _scalar("amplitude_deg"), _scalar("frequency_hz")
    r = ReferenceParameters().updated({"kind": "sines", "sines_amplitudes_deg": [amp.low, 30, amp.high],
                                       "sines_frequencies_hz": [freq.low, 0.5, freq.high],
                                       "sines_phases": [0.0, -2.0, 3.0]})
    assert r.sines_amplitudes_deg == (amp.low, 30.0, amp.high)
    assert r.sines_frequencies_hz == (freq.low, 0.5, freq.high)
    assert r.problems() == []


def test_sines_element_ranges_are_in_the_description():
    """A ROS array parameter carries no FloatingPointRange: its description states the range."""
    assert _scalar("sines_amplitudes_deg").description == "sines: amplitudes, each 0.0 to 60.0"
    assert _scalar("sines_frequencies_hz").description == "sines: frequencies, each 0.0 to 20.0"


# --- updated() -----------------------------------------------------------------------------
def test_updated_leaves_the_original_untouched_and_converts_ints():
    original = SmcParameters(c1=3600.0, c2=120.0)
    new = original.updated({"c1": 5000, "c2": 7})
    assert (original.c1, original.c2) == (3600.0, 120.0)
    assert (new.c1, new.c2) == (5000.0, 7.0)
    assert type(new.c1) is float and type(new.c2) is float
    assert new is not original and new != original
    assert original.updated({}) == original


def test_updated_keeps_ints_for_int_fields_and_converts_lists():
    s = SensorParameters().updated({"adc_bits": 12})
    assert s.adc_bits == 12 and type(s.adc_bits) is int
    r = ReferenceParameters().updated({"sines_amplitudes_deg": [1, 2], "sines_frequencies_hz": [1, 0.5],
                                       "sines_phases": [0, 0]})
    assert r.sines_amplitudes_deg == (1.0, 2.0)
    assert all(type(v) is float for v in r.sines_amplitudes_deg + r.sines_phases)


def test_failed_update_changes_nothing():
    original = PidParameters(kp=2.0, ki=1.0, kd=0.1)
    with pytest.raises(ParameterError, match="ki"):
        original.updated({"kp": 3.0, "ki": -1.0})
    assert (original.kp, original.ki) == (2.0, 1.0)


def test_groups_are_frozen_and_export_plain_values():
    p = ReferenceParameters()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.kind = "step"  # type: ignore[misc]
    d = p.as_dict()
    assert isinstance(d["sines_amplitudes_deg"], list)
    assert type(p).updated is ParameterGroup.updated
    assert ReferenceParameters().updated(d) == p


def test_total_inertia_adds_the_payload(plant_params):
    p = plant_params(payload_mass_kg=10.0, payload_lever_arm=0.3)
    assert p.total_inertia == pytest.approx(0.06 + 10.0 * 0.3 ** 2)
