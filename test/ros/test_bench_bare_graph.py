"""The benchmarks' bare graph (benchmarks/bench_wakeup.BareGraph) counts what it says it counts.

bench_graph.py prints its figures next to the real graph's as the machine's floor; these checks
keep the reference honest: every measurement is answered once and in order, the lock-step run
stops at its sample count, and the figures come from those counts.
"""
from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
import bench_wakeup  # noqa: E402

from circhyd_ros.ros.runtime import spin_for  # noqa: E402


def test_lockstep_bare_graph_answers_every_measurement_once():
    with bench_wakeup.bare_graph("events", lockstep=True, samples=300) as (graph, ex):
        assert graph is not None, "bare graph did not connect"
        graph.start()
        assert spin_for(ex, 30.0, graph.done)
        spin_for(ex, 0.05)                 # nothing beyond the last sample comes
    assert (graph.sent, graph.answered, graph.in_time) == (300, 300, 300)
    figures = graph.figures()
    assert figures["in_time"] == 100.0 and figures["lost"] == 0.0
    assert len(graph.latency_ns) == 300 and all(t > 0 for t in graph.latency_ns)
    assert 0.0 < figures["latency_p50"] <= figures["latency_p99"]


def test_realtime_bare_graph_ticks_at_1_khz_and_counts_late_answers():
    with bench_wakeup.bare_graph("events") as (graph, ex):
        assert graph is not None, "bare graph did not connect"
        graph.start()
        spin_for(ex, 0.5)
        graph.stop()
        spin_for(ex, 0.1)
    assert 400 <= len(graph.ticks) <= 510        # 1 kHz for 0.5 s; a loaded machine may drop some
    assert graph.sent == len(graph.ticks) + 1     # sample 0 goes out at start()
    assert graph.answered == graph.sent
    assert graph.in_time == len(graph.latency_ns) <= graph.sent
    figures = graph.figures()
    assert figures["in_time"] == pytest.approx(100.0 * graph.in_time / graph.sent)
    assert figures["jitter_p50"] >= 0.0


def test_an_answer_after_the_next_measurement_is_not_in_time():
    graph = bench_wakeup.BareGraph.__new__(bench_wakeup.BareGraph)   # the bookkeeping alone, no nodes
    graph.lockstep, graph.sent, graph.answered, graph.in_time, graph.latency_ns = False, 2, 0, 0, []
    graph._published_ns = 0
    graph._on_answer(b"")          # answers measurement 1 while measurement 2 is out: late
    assert (graph.answered, graph.in_time) == (1, 0)
    graph._on_answer(b"")          # answers measurement 2, the latest: in time
    assert (graph.answered, graph.in_time) == (2, 1)


def test_bare_graph_rejects_an_unknown_part():
    with pytest.raises(ValueError, match="unknown part"):
        bench_wakeup.BareGraph(None, "/x", parts=("filter",))
