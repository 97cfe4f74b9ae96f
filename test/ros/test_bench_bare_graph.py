"""The benchmarks' loop accounting: bench_wakeup.answer_figures and the bare graph.

bench_graph.py prints the real graph's and the bare graph's in-time and latency figures from
these, two ways (as the plant counts, and order-matched); these checks keep both honest: a late
answer must show as late in the order-matched figures even though the plant's count cannot see
it, a lost message must void the order-matched figures, and the bare graph must answer every
measurement once.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_wakeup  # noqa: E402
from bench_wakeup import answer_figures  # noqa: E402

from circhyd_ros.ros.runtime import spin_for  # noqa: E402

MS = 1_000_000


def _samples(n: int) -> list[int]:
    return [k * MS for k in range(n)]


def test_answers_within_the_period_are_in_time_both_ways():
    f = answer_figures(_samples(100), [k * MS + 200_000 for k in range(100)])
    assert f["in_time"] == f["plant_in_time"] == 100.0
    assert f["latency_p50"] == f["latency_p99"] == f["plant_latency_p99"] == pytest.approx(200.0)
    assert f["unanswered"] == 0


def test_answers_a_period_late_are_late_order_matched_though_the_plant_counts_them_in_time():
    f = answer_figures(_samples(100), [k * MS + 1_200_000 for k in range(100)])
    assert f["in_time"] == 0.0 and f["latency_p99"] == pytest.approx(1200.0)
    # the plant takes each answer for the next sample's, 200 us after it went out
    assert f["plant_in_time"] == pytest.approx(100.0 * 98 / 99)
    assert f["plant_latency_p99"] == pytest.approx(200.0)


def test_one_late_answer_counts_once_late_and_its_latency_is_kept():
    arrivals = [k * MS + 200_000 for k in range(100)]
    arrivals[40] = 41 * MS + 100_000                   # sample 40's answer after sample 41 went out
    f = answer_figures(_samples(100), arrivals)
    assert f["in_time"] == pytest.approx(100.0 * 98 / 99)
    assert f["plant_in_time"] == pytest.approx(100.0 * 98 / 99)     # window 40 is empty
    assert 200.0 < f["latency_p99"] <= 1100.0 and f["unanswered"] == 0      # the late answer shows


def test_a_lost_answer_voids_the_order_matched_figures():
    arrivals = [k * MS + 200_000 for k in range(100) if k != 10]
    f = answer_figures(_samples(100), arrivals)
    assert f["unanswered"] == 1
    assert math.isnan(f["in_time"]) and math.isnan(f["latency_p99"])
    assert f["plant_in_time"] == pytest.approx(100.0 * 98 / 99)


def test_extra_commands_void_the_order_matched_figures():
    arrivals = sorted([k * MS + 200_000 for k in range(100)] + [50 * MS + 600_000])    # a watchdog null mid-run
    f = answer_figures(_samples(100), arrivals)
    assert f["extra"] == 1 and f["unanswered"] == 0
    assert math.isnan(f["in_time"]) and math.isnan(f["latency_p50"])
    assert f["plant_in_time"] == 100.0


def test_answers_long_after_the_last_sample_are_not_the_loops():
    arrivals = [k * MS + 200_000 for k in range(100)] + [99 * MS + 6 * MS]    # a watchdog null after the stop
    f = answer_figures(_samples(100), arrivals)
    assert f["unanswered"] == 0 and f["in_time"] == 100.0


def test_lockstep_bare_graph_answers_every_measurement_once():
    with bench_wakeup.bare_graph("events", lockstep=True, samples=300) as (graph, ex):
        assert graph is not None, "bare graph did not connect"
        graph.start()
        assert spin_for(ex, 30.0, graph.done)
        spin_for(ex, 0.05)                 # nothing beyond the last sample comes
    assert graph.sent == graph.answered == 300
    figures = graph.figures()
    assert figures["unanswered"] == 0 and figures["in_time"] == 100.0
    assert 0.0 < figures["latency_p50"] <= figures["latency_p99"]


def test_realtime_bare_graph_ticks_at_1_khz():
    with bench_wakeup.bare_graph("events") as (graph, ex):
        assert graph is not None, "bare graph did not connect"
        graph.start()
        spin_for(ex, 0.5)
        graph.stop()
        spin_for(ex, 0.1)
    assert 400 <= len(graph.ticks) <= 510        # 1 kHz for 0.5 s; a loaded machine may drop some
    assert graph.sent == len(graph.ticks) + 1     # sample 0 goes out at start()
    assert graph.answered == graph.sent
    figures = graph.figures()
    assert figures["unanswered"] == 0 and 0.0 < figures["in_time"] <= 100.0
    assert figures["jitter_p50"] >= 0.0


def test_bare_graph_rejects_an_unknown_part():
    with pytest.raises(ValueError, match="unknown part"):
        bench_wakeup.BareGraph(None, "/x", parts=("filter",))
