"""Any sample rate from 100 to 2000 Hz: the filter's epoch, the detector's window and
the stays are times; counts are derived at the data's (or the source's) rate."""

import numpy as np
import pytest

from daq.daemon.pipeline import Pipeline
from daq.post.simulation import simulate_survey, summary
from hal.button import DinButton
from hal.config import ButtonConfig
from hal.fake import FakeBoard
from hal.sim import Scenario, simulate_scenario
from ins import eskf, metrics
from ins.config import NavConfig


@pytest.mark.parametrize("rate", [100.0, 200.0, 2000.0])
def test_the_smoother_surveys_at_any_rate_with_its_epoch_and_window_in_seconds(rate):
    sim, marks, r = simulate_survey(NavConfig(), Scenario(interval=20.0, rate_hz=rate, seed=1))
    s = summary(sim, marks, r)
    cfgv = r.navigator.strategy._cfgv
    assert cfgv[eskf.C_M] == round(0.02 * rate)  # 50 Hz epochs at every rate
    assert cfgv[eskf.C_WIN] == max(2, round(0.05 * rate))  # a 50 ms window
    assert s["segments"] == 9 and s["problems"] == []
    # (with the counts of 500 Hz, 10 samples an epoch and a 25-sample window, 2000 Hz
    # ended at 1.21 m: a 12.5 ms window and 5 ms epochs)
    assert s["eps_h"] < 0.8 and s["eps_v"] < 0.1


@pytest.mark.parametrize("rate", [100.0, 2000.0])
def test_the_paper_method_at_any_rate(rate):
    cfg = NavConfig(strategy="stop-and-go")
    sim, marks, r = simulate_survey(cfg, Scenario(interval=20.0, rate_hz=rate, seed=2))
    s = summary(sim, marks, r)
    assert s["segments"] == 9 and s["eps_h"] < 6.0 and s["problems"] == []


def test_the_daemons_pipeline_at_200_hz():
    sc = Scenario(interval=20.0, seed=3, rate_hz=200.0)
    board = FakeBoard.from_sim(scenario=sc)
    truth = simulate_scenario(sc).truth
    got = []
    p = Pipeline(
        NavConfig(),
        board.cal,
        "s",
        lambda t, m: got.append((t, m)),
        {"pos": 0, "seg": 0, "event": 0, "status": 0},
        rate_hz=200.0,
        pos_rate_hz=50.0,
        button=DinButton(ButtonConfig(source="din")),
    )
    blk = board.block()
    for a in range(0, len(blk), 8):  # 40 ms reads
        p.feed(blk[a : a + 8])
    p.nav.finish()
    segs = [m for t, m in got if t == "seg"]
    pos = [m for t, m in got if t == "pos"]
    assert len(segs) == 9 and abs(pos[1].t - pos[0].t - 0.02) < 1e-9  # 50 Hz of 200
    k = int(round(segs[-1].t_stop * 200.0))
    assert metrics.eps_h(np.array(segs[-1].end), truth.r[k]) < 1.0


def test_a_window_that_does_not_fit_the_rate_is_refused_naming_the_field():
    cfg = NavConfig(detector_window=0.5)
    assert cfg.samples("detector_window", 2000.0) == 1000
    with pytest.raises(ValueError, match="detector_window: 0.5 s is 1500 samples at 3000 Hz"):
        cfg.samples("detector_window", 3000.0)


def test_the_daemon_config_checks_the_window_at_the_boards_rate():
    from daq.config import ConfigError, parse_config

    ok = parse_config(
        {"source": {"kind": "fake", "rate_hz": 2000.0}, "navigation": {"detector_window": 0.5}}
    )
    assert ok.navigation.samples("detector_window", 2000.0) == 1000
    with pytest.raises(
        ConfigError,
        match="navigation.detector_window: 0.5 s is 2000 samples at 4000 Hz, more than 1024",
    ):
        parse_config(
            {"source": {"kind": "fake", "rate_hz": 4000.0}, "navigation": {"detector_window": 0.5}}
        )
