"""Campaigns on a Dask LocalCluster (loopback, 2 worker processes): the local pool's results,
the same progress lines and the same per-run cache."""
from __future__ import annotations

import argparse

import pytest
from distributed import LocalCluster

from circhyd_ros.report.cluster import SchedulerError, campaign_executor, dask_executor, scheduler_address
from circhyd_ros.report.comparison import comparison_runs, run_comparison
from circhyd_ros.report.robustness import run_campaign, scenario_matrix

DURATION = 0.3   # s: short runs, the metrics cover their second half


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1", protocol="tcp") as local_cluster:
        yield local_cluster


def _figures(rows):
    return [{k: v for k, v in row.items() if k != "wall_time_s"} for row in rows]


def test_robustness_on_dask_equals_the_local_pool_and_resumes_from_its_cache(cluster, tmp_path):
    scenarios = scenario_matrix(full=False, laws=["afsmc", "pid"], duration=DURATION)[:4]
    local = run_campaign(scenarios, tmp_path / "local", jobs=2, progress=None)
    lines: list[str] = []
    with campaign_executor(cluster.scheduler_address) as executor:
        on_dask = run_campaign(scenarios, tmp_path / "dask", executor=executor, progress=lines.append)
    assert all(row["status"] == "ok" for row in local)
    assert _figures(on_dask) == _figures(local)
    assert lines[0].endswith("4 runs, 0 cached, 4 to run") and len(lines) == 5
    assert sorted(line.split("]")[0] for line in lines[1:]) == [f"[{i}/4" for i in range(1, 5)]
    assert len(list((tmp_path / "dask" / "cache").glob("*.json"))) == 4
    again: list[str] = []
    with campaign_executor(cluster.scheduler_address) as executor:
        resumed = run_campaign(scenarios, tmp_path / "dask", executor=executor, progress=again.append)
    assert again == ["robustness: 4 runs, 4 cached, 0 to run"]
    assert _figures(resumed) == _figures(on_dask)


def test_compare_on_dask_equals_the_local_pool(cluster):
    specs = comparison_runs(["pid", "afsmc"], ["tuned"], [2], DURATION)
    local = run_comparison(specs, jobs=2, progress=None)
    with dask_executor(cluster.scheduler_address) as executor:
        on_dask = run_comparison(specs, progress=None, executor=executor)
    assert [o.status for o in on_dask] == ["ok", "ok"]
    for a, b in zip(local, on_dask):
        assert a.spec == b.spec
        assert a.metrics == b.metrics


def test_scheduler_address_form():
    assert scheduler_address("tcp://127.0.0.1:8786") == "tcp://127.0.0.1:8786"
    for bad in ("127.0.0.1:8786", "tcp://127.0.0.1", "tcp://127.0.0.1:0", "tcp://host:70000", "http://h:1"):
        with pytest.raises(argparse.ArgumentTypeError, match="tcp://HOST:PORT"):
            scheduler_address(bad)


def test_an_unreachable_scheduler_is_one_error():
    with pytest.raises(SchedulerError, match="cannot reach the Dask scheduler at tcp://127.0.0.1:9"):
        with dask_executor("tcp://127.0.0.1:9", timeout=1.0):
            pass
