"""The smoother study's bookkeeping: rows grouped by sensor-residual set, a section
of the report per set, the figures of each set from its own rows only."""

import math

from daq.study.smoother import report, summarize


def _row(strategy, interval, eps, residuals, nhc=None, seed=1):
    return {
        "interval": interval,
        "seed": seed,
        "strategy": strategy,
        "jitter": 0.0,
        "eps_h": eps,
        "eps_v": eps / 10,
        "samples": 1000,
        "seconds": 0.01,
        "nees_h": 2.0 if strategy == "smoother" else math.nan,
        "sigma_h": 0.1,
        "nhc": nhc,
        "residuals": residuals,
    }


def test_each_residual_set_is_summarized_from_its_own_rows():
    rows = []
    for seed, (p, s) in enumerate([(0.9, 0.3), (1.1, 0.2), (1.0, 0.25)]):
        rows += [
            _row("stop-and-go", 10.0, p, "drawn", seed=seed),
            _row("smoother", 10.0, s, "drawn", nhc=True, seed=seed),
            _row("stop-and-go", 10.0, 0.8, "fixed", seed=seed),
            _row("smoother", 10.0, 0.4, "fixed", nhc=True, seed=seed),
            _row("smoother", 10.0, 0.5, "fixed", nhc=False, seed=seed),
        ]
    s = summarize(rows)
    assert list(s) == ["fixed", "drawn"]
    assert s["drawn"]["ratio_paper10_smoother10"] == 1.0 / 0.25
    assert s["fixed"]["ratio_paper10_smoother10"] == 0.8 / 0.4
    assert math.isnan(s["drawn"]["table"][10.0]["smoother_nhc_off"])
    text = report(s)
    assert text.index("residuals fixed") < text.index("residuals drawn")
    assert "eps_h NHC off" in text.split("residuals drawn")[0]
    assert "eps_h NHC off" not in text.split("residuals drawn")[1]
    assert "- ratio_paper10_smoother10: 4.000" in text
