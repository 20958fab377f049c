"""The paper's study in simulation: a small run (2 seeds, 2 stop intervals) for the
shape of the outputs and one physical fact per study."""

import csv

import numpy as np
import pytest

from daq.cli import main
from daq.study import configs as cf
from daq.study.budget import analytic, simulated
from daq.study.runner import run_all, run_one
from daq.study.summary import CSV_COLUMNS, Stats, conclusions

SEEDS = (1, 2)
INTERVALS = (10.0, 50.0)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """One small `insd experiment paper` through the CLI (both cores)."""
    out = tmp_path_factory.mktemp("study")
    argv = [
        "experiment",
        "paper",
        "--out",
        str(out),
        "--seeds",
        "2",
        "--jobs",
        "2",
        "--intervals",
        "10,50",
        "--mark-errors",
        "0,-0.5,0.5",
        "--quiet",
    ]
    assert main(argv) == 0
    with open(out / "results.csv") as fh:
        rows = list(csv.DictReader(fh))
    return out, rows


def _stats(rows):
    res = []
    for r in rows:
        c = cf.RunConfig(
            strategy=r["strategy"],
            speed=float(r["speed"]),
            interval=float(r["interval"]) if r["interval"] else None,
            gyro=r["gyro"],
            accel=r["accel"],
            bias_correction=r["bias_correction"] == "True",
            gravity=r["gravity"],
            mark_error=float(r["mark_error"]),
        )
        res.append(
            {
                "config": c,
                "eps_h": float(r["eps_h"]),
                "eps_v": float(r["eps_v"]),
                "max_h": float(r["max_h"]),
            }
        )
    return Stats(res)


def test_outputs_have_the_expected_shape(study):
    out, rows = study
    studies = cf.paper_studies(INTERVALS, (0.0, -0.5, 0.5))
    n_configs = len(cf.unique(studies))
    assert len(rows) == n_configs * len(SEEDS)
    assert list(rows[0]) == CSV_COLUMNS
    assert {int(r["seed"]) for r in rows} == set(SEEDS)
    assert all(np.isfinite(float(r["eps_h"])) for r in rows)
    text = (out / "summary.md").read_text()
    for k in range(1, 6):
        assert f"({k})" in text
    assert "supported" in text and "90th percentile" in text
    assert "ja5v()" in text and "Assumptions" in text  # sensor models and assumptions
    for png in (
        "fig5_plan_nonstop_speeds.png",
        "fig6_eps_h_vs_speed.png",
        "fig7_plan_stopgo_vs_nonstop.png",
        "fig9_bias_budget.png",
        "fig10_bias_correction.png",
    ):
        assert (out / png).stat().st_size > 10_000


def test_speed_study_faster_is_better_nonstop(study):
    s = _stats(study[1])
    assert s.median(cf.nonstop(2.7)) < s.median(cf.nonstop(0.9))


def test_interval_study_stop_and_go_beats_nonstop(study):
    s = _stats(study[1])
    for g in cf.GYROS:
        assert s.median(cf.stopgo(10.0, gyro=g)) < 0.1 * s.median(cf.nonstop(1.4, gyro=g))
        assert s.median(cf.stopgo(10.0, gyro=g)) < s.median(cf.stopgo(50.0, gyro=g))


def test_bias_study_correction_helps_stop_and_go(study):
    s = _stats(study[1])
    off = cf.stopgo(10.0, bias_correction=False)
    assert s.median(cf.stopgo(10.0)) < 0.5 * s.median(off)


def test_timing_study_half_a_second_late_is_worse(study):
    s = _stats(study[1])
    assert s.median(cf.stopgo(10.0, mark_error=0.5)) > s.median(cf.stopgo(10.0))


def test_gravity_study_measured_g_absorbs_a_scale_factor_error(study):
    s = _stats(study[1])
    kw = dict(accel="ja5v-sf1", bias_correction=False)
    assert s.median(cf.nonstop(**kw), "eps_v") < 0.5 * s.median(
        cf.nonstop(gravity="normal", **kw), "eps_v"
    )


def test_conclusions_get_a_verdict_each(study):
    verdicts = conclusions(_stats(study[1]), INTERVALS)
    assert len(verdicts) == 5
    assert all(v is not None for _, v, _ in verdicts)


def test_budget_gyro_angle_grows_as_bias_times_time():
    sim = simulated("fog")
    model = analytic("fog", sim["t"])
    # roll from the x gyro: omega_B t, to a few percent at 60 s
    assert sim["ang"][-1, 0] == pytest.approx(model["ang"][-1, 0], rel=0.03)


def test_runs_are_reproducible_and_in_process_matches_pool():
    c = cf.stopgo(50.0)
    a = run_one(c, 3)
    b = run_all([c], [3], jobs=1, progress=False)[0]
    assert a["eps_h"] == b["eps_h"] and a["eps_v"] == b["eps_v"]


def test_new_stop_strategy_joins_the_interval_study(monkeypatch):
    monkeypatch.setattr(cf, "STRATEGIES", ("nonstop", "stop-and-go", "smoother"))
    rows = cf.interval_study((10.0,))
    assert {c.strategy for c in rows} == {"stop-and-go", "smoother"}
