"""Robust-adaptive remedies of the sliding-mode laws and the physical projection bounds of (21)."""
from __future__ import annotations

import itertools
import math

import pytest

from circhyd_ros.core.control.registry import make_controller
from circhyd_ros.core.differentiators import StateEstimate
from circhyd_ros.core.control.afsmc import AfsmcParameters
from circhyd_ros.core.control.asmc import AsmcParameters
from circhyd_ros.core.params import ParameterError, PlantParameters
from circhyd_ros.core.plant import (UNCERTAIN_PARAMETERS, generalized_parameter_ranges, generalized_parameters,
                                    perturbed_parameters)
from circhyd_ros.core.reference import ReferenceSample

T = 1.0e-3


def test_supply_pressure_scales_the_flow_gain_by_its_square_root():
    p = PlantParameters()
    q = perturbed_parameters(p, {"supply_pressure": 0.7})
    assert q.supply_pressure == pytest.approx(0.7 * p.supply_pressure)
    assert q.flow_gain == pytest.approx(math.sqrt(0.7) * p.flow_gain)
    assert q.discharge_area_gradient == pytest.approx(p.discharge_area_gradient)   # the same valve orifice
    leak = perturbed_parameters(p, {"leakage": 1.3})
    assert (leak.internal_leakage, leak.external_leakage) == pytest.approx(
        (1.3 * p.internal_leakage, 1.3 * p.external_leakage))


def test_ranges_hold_every_plant_of_the_box():
    nominal = PlantParameters()
    ranges = generalized_parameter_ranges(nominal, 0.3, (0.0, 20.0))
    for factors in itertools.product((0.7, 1.0, 1.3), repeat=len(UNCERTAIN_PARAMETERS)):
        for mass in (0.0, 7.0, 20.0):
            plant = perturbed_parameters(nominal.updated({"payload_mass_kg": mass}),
                                         dict(zip(UNCERTAIN_PARAMETERS, factors)))
            g = generalized_parameters(plant)
            for (lo, hi), v in zip(ranges, (g.phi_1, g.phi_2, g.phi_3)):
                assert lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)
    # a wider box, a wider range; the nominal plant inside
    wider = generalized_parameter_ranges(nominal, 0.5, (0.0, 20.0))
    assert all(w[0] < r[0] and w[1] > r[1] for w, r in zip(wider, ranges))


@pytest.mark.parametrize("cls", [AsmcParameters, AfsmcParameters])
def test_default_projection_bounds_are_the_stated_ranges(cls):
    """phi_min/max of (21) enclose phi of (9) over +-30 % and 0-20 kg, with at most 10 % to spare."""
    p = cls()
    for i, (lo, hi) in enumerate(generalized_parameter_ranges(PlantParameters(), 0.3, (0.0, 20.0)), start=1):
        pmin, pmax = getattr(p, f"phi_{i}_min"), getattr(p, f"phi_{i}_max")
        assert pmin <= lo and pmax >= hi
        assert pmin >= lo / 1.1 and pmax <= 1.1 * hi, (i, pmin, pmax, lo, hi)


def _asmc(**kw):
    return make_controller("asmc", AsmcParameters().updated({"adaptation_dead_zone": 0.0, **kw}), T, 10.0)


def test_sigma_modification_pulls_the_estimates_back_to_their_start():
    c = _asmc(sigma_modification=2.0, gamma_1=0.0, gamma_2=0.0, gamma_3=0.0)
    p = c.params
    c.phi_hat = [p.phi_1_max, p.phi_2_max, p.phi_3_max]
    for _ in range(500):        # 0.5 s, s = 0 all along
        c.update(StateEstimate(0.0, 0.0, 0.0), ReferenceSample(0.0, 0.0, 0.0, 0.0))
    for i, v in enumerate(c.phi_hat, start=1):
        start, top = getattr(p, f"phi_{i}_initial"), getattr(p, f"phi_{i}_max")
        assert (v - start) / (top - start) == pytest.approx(math.exp(-1.0), rel=2e-3)   # Euler over 500 steps


def test_e_modification_leaks_in_proportion_to_s():
    still = _asmc(e_modification=1e-2, gamma_1=0.0, gamma_2=0.0, gamma_3=0.0)
    moving = _asmc(e_modification=1e-2, gamma_1=0.0, gamma_2=0.0, gamma_3=0.0)
    for c in (still, moving):
        c.phi_hat[1] = c.params.phi_2_max
    still.update(StateEstimate(0.0, 0.0, 0.0), ReferenceSample(0.0, 0.0, 0.0, 0.0))
    moving.update(StateEstimate(0.0, 0.0, 0.0), ReferenceSample(0.0, 0.0, 100.0, 0.0))   # s = e3 = 100
    assert still.phi_hat[1] == still.params.phi_2_max
    leak = 1e-2 * 100.0 * (moving.params.phi_2_max - moving.params.phi_2_initial) * T
    assert moving.phi_hat[1] == pytest.approx(moving.params.phi_2_max - leak)


def test_integral_term_enters_the_surface_and_is_bounded_by_hurwitz():
    c = _asmc(integral_gain=1.0e5, gamma_1=0.0, gamma_2=0.0, gamma_3=0.0)
    e = 1e-3
    first = c.update(StateEstimate(-e, 0.0, 0.0), ReferenceSample(0.0, 0.0, 0.0, 0.0))
    second = c.update(StateEstimate(-e, 0.0, 0.0), ReferenceSample(0.0, 0.0, 0.0, 0.0))
    assert second.sliding_surface - first.sliding_surface == pytest.approx(1.0e5 * e * T)
    plain = _asmc()
    assert plain.update(StateEstimate(-e, 0.0, 0.0), ReferenceSample(0.0, 0.0, 0.0, 0.0)).sliding_surface == \
        pytest.approx(plain.params.c1 * e)
    p = AsmcParameters()
    with pytest.raises(ParameterError, match="Hurwitz"):
        p.updated({"integral_gain": p.c1 * p.c2})


def test_desired_compensation_uses_the_reference_in_the_equivalent_control():
    ref = ReferenceSample(0.0, 1.0, 2.0, 0.0)
    x = StateEstimate(0.0, 5.0, 7.0)
    out = {}
    for desired in (False, True):
        c = _asmc(desired_compensation=desired, gamma_1=0.0, gamma_2=0.0, gamma_3=0.0)
        ph1, ph2, ph3 = c.phi_hat
        p = c.params
        out[desired] = c.update(x, ref).equivalent - ph1 * (p.c1 * (1.0 - 5.0) + p.c2 * (2.0 - 7.0))
    assert out[False] == pytest.approx(ph2 * 5.0 + ph3 * 7.0)
    assert out[True] == pytest.approx(ph2 * 1.0 + ph3 * 2.0)


def test_metrics_report_the_plants_phi_and_the_estimates_error():
    from circhyd_ros.core.closed_loop import ExperimentConfig, simulate

    config = ExperimentConfig(law="asmc", duration=0.2, plant=PlantParameters(payload_mass_kg=10.0))
    m = simulate(config).metrics
    g = generalized_parameters(config.plant)
    assert m["phi_true"] == [g.phi_1, g.phi_2, g.phi_3]
    assert m["phi_hat_relative_error_final"] == pytest.approx(
        [abs(h - v) / v for h, v in zip(m["phi_hat_final"], m["phi_true"])])
    assert m["phi_hat_relative_error_final"][0] > 0.5      # phi_hat_1(0) is the no-payload value
