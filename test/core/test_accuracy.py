"""Closed-loop accuracy goals of the foundation issue, in deterministic pure-core runs.

Nonlinear plant (1)-(8), sensor quantization and noise, the tracking filter, the paper's
trajectory 20 deg sin(pi t/2) for 40 s, metrics over 20-40 s (the paper's "after 20 seconds").
These runs do not depend on machine load: every number follows from the seed.
"""
from __future__ import annotations

import functools
from pathlib import Path

import pytest

from circhyd_ros.core.closed_loop import simulate
from circhyd_ros.ros.node_params import experiment_from_files

CONFIG = Path(__file__).resolve().parents[2] / "config"


@functools.lru_cache(maxsize=None)
def metrics(law: str, payload_kg: float, files: tuple[str, ...] = (), duration: float = 40.0) -> dict:
    config = experiment_from_files([CONFIG / f for f in files], duration=duration, law=law, payload_kg=payload_kg)
    return simulate(config).metrics


@pytest.mark.parametrize("payload_kg, max_error_deg", [(0.0, 0.25), (10.0, 0.30)])
def test_afsmc_meets_the_accuracy_goals(payload_kg, max_error_deg):
    m = metrics("afsmc", payload_kg)
    assert m["finite"]
    assert m["max_abs_error_deg"] < max_error_deg
    assert m["max_abs_error_deg"] < 0.2           # the stretch goal, both cases
    if payload_kg == 0.0:
        assert m["rms_error_deg"] < 0.15
    assert m["max_abs_u_v"] < 1.0
    assert m["saturation_fraction"] == 0.0


def test_afsmc_is_ahead_of_smc_with_the_payload():
    assert metrics("afsmc", 10.0)["max_abs_error_deg"] < metrics("smc", 10.0)["max_abs_error_deg"]


def test_the_papers_gains_go_unstable_on_the_table_2_plant():
    """Table 3's phi_3 start (9.6e-3) is 20x the 4.8e-4 that Table 2 implies: see paper_gains.yaml.

    10 s suffice (metrics over 5-10 s): the run leaves the trajectory within a second, and once the
    valve saturates the stiff plant needs many sub-steps per sample.
    """
    m = metrics("afsmc", 0.0, ("paper_gains.yaml",), 10.0)
    assert m["max_abs_error_deg"] > 5.0


def test_the_papers_pid_gains_in_si_units_track_poorly_but_stably():
    m = metrics("pid", 0.0, ("paper_gains.yaml",))
    assert m["finite"] and m["saturation_fraction"] == 0.0
    assert 1.0 < m["max_abs_error_deg"] < 20.0
