"""The studies on a Dask cluster (a LocalCluster here): the same results as in one
process, run for run."""

from __future__ import annotations

import math

import pytest

from daq.study.configs import RunConfig
from daq.study.runner import run_all

distributed = pytest.importorskip("distributed", reason="dask.distributed not installed")


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as c:
        yield c.scheduler_address


def test_the_paper_s_runs_on_dask_equal_the_local_ones(cluster):
    configs = [
        RunConfig(strategy="stop-and-go", interval=20.0),
        RunConfig(strategy="nonstop", interval=None, speed=2.0),
    ]
    local = run_all(configs, [1, 2], jobs=1, progress=False)
    remote = run_all(configs, [1, 2], progress=False, dask=cluster)
    assert [(r["config"], r["seed"]) for r in remote] == [(r["config"], r["seed"]) for r in local]
    for a, b in zip(local, remote, strict=True):
        assert {k: a[k] for k in ("eps_h", "eps_v", "max_h", "segments")} == {
            k: b[k] for k in ("eps_h", "eps_v", "max_h", "segments")
        }


def test_the_smoother_study_on_dask_equals_the_local_one(cluster):
    from daq.study.smoother import run_study

    kw = {"seeds": 1, "intervals": (30.0,), "residuals": ("drawn",)}
    local = run_study(**kw, jobs=1)
    remote = run_study(**kw, dask=cluster)

    def same(r):  # the run's figures, NaN (no covariance) as None so that it compares
        return {
            k: None if isinstance(v, float) and math.isnan(v) else v
            for k, v in r.items()
            if k != "seconds"
        }

    assert len(local) == len(remote) > 1
    assert [same(r) for r in local] == [same(r) for r in remote]


def test_an_unreachable_scheduler_is_a_clear_error(capsys, tmp_path):
    from daq.cli import main

    code = main(["experiment", "smoother", "--seeds", "1", "--dask", "tcp://127.0.0.1:9"])
    assert code == 2
    assert "cannot reach the scheduler at tcp://127.0.0.1:9" in capsys.readouterr().err
