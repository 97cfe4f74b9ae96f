"""The fast core reads the reference objects through their public accessors only."""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

from circhyd_ros.core.differentiators import LevantDifferentiator, TrackingFilter, tracking_filter_gains
from circhyd_ros.core.params import FilterParameters, PlantParameters
from circhyd_ros.core.plant import EQUATION_CONSTANTS, equation_constants
from circhyd_ros.core.reference import FourierSeries, SmoothStep, SumOfSines

FAST = Path(__file__).resolve().parents[2] / "circhyd_ros" / "core" / "fast"


@pytest.mark.parametrize("path", sorted(FAST.glob("*.py")), ids=lambda p: p.name)
def test_no_private_attribute_of_another_object_is_read(path):
    tree = ast.parse(path.read_text())
    private = [(node.lineno, ast.unparse(node)) for node in ast.walk(tree)
               if isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
               and ast.unparse(node.value) not in ("self", "super()")]     # a subclass's own and its base's
    imported = [(node.lineno, alias.name) for node in ast.walk(tree) if isinstance(node, ast.ImportFrom)
                and node.level > 0 for alias in node.names if alias.name.startswith("_")]
    assert not private and not imported, (private, imported)


def test_accessors_return_what_the_objects_compute_with():
    sines = SumOfSines([0.5, 0.1], [0.25, 1.0], [0.0, 0.3], offset=0.2)
    assert sines.offset == 0.2 and sines.terms[1][1] == pytest.approx(2.0 * 3.141592653589793)
    fourier = FourierSeries(0.1, [0.2, 0.3], [0.4, 0.5], period=4.0)
    assert (fourier.mean, fourier.cosines, fourier.sines) == (0.1, (0.2, 0.3), (0.4, 0.5))
    assert fourier.angular_frequency == pytest.approx(3.141592653589793 / 2.0)
    step = SmoothStep(0.1, 0.6, 1.0, 2.0)
    assert (step.start, step.height, step.t0, step.duration) == (0.1, 0.5, 1.0, 2.0)
    params = FilterParameters()
    assert TrackingFilter(0.001, params).gains == tracking_filter_gains(0.001, params.bandwidth_hz)
    levant = LevantDifferentiator(0.001, params)
    assert levant.substep == pytest.approx(0.001 / params.levant_substeps)
    assert levant.gains[2] == pytest.approx(1.1 * params.levant_lipschitz)
    constants = equation_constants(PlantParameters().validated())
    assert tuple(constants) == EQUATION_CONSTANTS
    assert constants["ps"] == PlantParameters().supply_pressure
