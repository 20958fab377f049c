"""A known point far outside its and the estimate's sigmas is a blunder: refused with the
figures and the test (a chi-square gate, ``navigation.known_point_gate``), never applied
as an update that drives the filter to 72 m/s while standing still."""

from __future__ import annotations

import re

import httpx
import numpy as np
import pytest

from daq.config import ConfigError, parse_config
from daq.post.playback import find_recordings, summarize
from hal.sim import simulate
from hal.sim.sensors import imu_spec
from ins.config import NavConfig
from ins.knownpoints import KnownPointRefused
from ins.marks import Phase
from ins.navigator import make_navigator
from ins.state import R
from ins.survey import run_survey


@pytest.fixture(scope="module")
def sim():
    return simulate(interval=20.0, seed=3)


def cfg(sim, **kw):
    return NavConfig(strategy="smoother", imu=imu_spec(sim.accel, sim.gyro), **kw)


def at_stop(sim, k: int = 1, after: float = 0.5):
    """(t, true position) ``after`` s into the k-th stop."""
    t = [t for kind, t in sim.marks if kind == "stop"][k] + after
    return t, sim.truth.r[int(np.searchsorted(sim.samples[:, 0], t))]


def errors(sim, r):
    return np.linalg.norm(r.corrected - sim.truth.r, axis=1)


def test_a_point_100_m_off_at_a_stop_is_refused_with_its_figures_and_the_survey_goes_on(sim):
    free = run_survey(sim.samples, sim.marks, cfg(sim), sim.earth)
    t, truth = at_stop(sim)
    wrong = [(t, truth + [100.0, 0.0, 0.0], 0.005)]
    r = run_survey(sim.samples, sim.marks, cfg(sim), sim.earth, known_points=wrong)
    (p,) = [p for p in r.problems if "known point refused" in p]
    m = re.search(
        r"([0-9.]+) m horizontally .*its 1-sigma ([0-9.]+) m horizontally.*"
        r"the point's 0.005 m\): chi-square ([0-9.e+]+) over 3 degrees, beyond "
        r"the gate 16.27 \(known_point_gate",
        p,
    )
    assert m, p
    assert abs(float(m.group(1)) - 100.0) < 1.0 and float(m.group(2)) < 1.0
    assert float(m.group(3)) > 1e4
    assert r.navigator.strategy.known_points_used == 0
    # not applied: the survey as without it, bit for bit
    assert np.array_equal(r.corrected, free.corrected)
    assert errors(sim, r).max() < 2.0


def test_without_the_gate_the_same_point_wrecks_the_survey(sim):
    """Why the gate: the blunder applied (known_point_gate = 0, no test)."""
    t, truth = at_stop(sim)
    wrong = [(t, truth + [100.0, 0.0, 0.0], 0.005)]
    r = run_survey(
        sim.samples, sim.marks, cfg(sim, known_point_gate=0), sim.earth, known_points=wrong
    )
    assert r.navigator.strategy.known_points_used == 1
    assert errors(sim, r).max() > 50.0


def test_a_point_within_its_sigmas_is_still_taken(sim):
    t, truth = at_stop(sim)
    r = run_survey(sim.samples, sim.marks, cfg(sim), sim.earth, known_points=[(t, truth, 0.005)])
    assert r.navigator.strategy.known_points_used == 1
    assert not [p for p in r.problems if "known point" in p]


def test_a_point_given_while_moving_is_tested_at_the_stop_it_waits_for(sim):
    """Given on the stop mark's own sample (before the navigator turns to stopped, as a
    CSV's point column at its stop row): tested at the stop, dropped with a problem."""
    t, truth = at_stop(sim, after=0.0)
    r = run_survey(
        sim.samples,
        sim.marks,
        cfg(sim, refine_marks=False),
        sim.earth,
        known_points=[(t - 1e-6, truth + [0.0, 0.0, 20.0], 0.005)],
    )
    assert r.navigator.strategy.known_points_used == 0
    (m,) = [
        m
        for p in r.problems
        if (
            m := re.match(
                r"stop at t=([0-9.]+) s: known point "
                r"refused: .*\+19.9[0-9]* m vertically",
                p,
            )
        )
    ]
    assert abs(float(m.group(1)) - t) < 0.01, r.problems
    ok = run_survey(
        sim.samples,
        sim.marks,
        cfg(sim, refine_marks=False),
        sim.earth,
        known_points=[(t - 1e-6, truth, 0.005)],
    )
    assert ok.navigator.strategy.known_points_used == 1


def test_the_strategy_refuses_at_the_call_and_keeps_the_stays_pending_point(sim):
    nav = make_navigator(cfg(sim))
    t, truth = at_stop(sim)
    k = int(np.searchsorted(sim.samples[:, 0], t))
    for kind, tm in sim.marks:
        nav.mark(kind, tm)
    nav.process(sim.samples[:k])
    assert nav.phase == Phase.STOPPED
    est = nav.state[R].copy()
    nav.known_point(est + [0.01, 0.0, 0.0], 0.005)  # within: pending
    with pytest.raises(KnownPointRefused, match="chi-square"):
        nav.known_point(est + [0.0, 30.0, 0.0], 0.005)
    with pytest.raises(ValueError, match="sigma > 0"):
        nav.known_point(est, -1.0)
    nav.process(sim.samples[k : k + 500])
    assert nav.strategy.known_points_used == 1  # the first one, at the next epoch at rest


def test_the_gate_is_a_navigation_setting_named_in_its_errors():
    assert NavConfig().known_point_gate == 16.27
    nav = parse_config({"navigation": {"known_point_gate": 30}}).navigation
    assert nav.nav_config().known_point_gate == 30
    with pytest.raises(ConfigError, match="navigation.known_point_gate: .*greater than or"):
        parse_config({"navigation": {"known_point_gate": -1}})


def test_the_daemon_refuses_a_point_100_m_off_from_the_page_and_stays_at_rest(daemon_factory):
    """The fake board's own button, the smoother: at a stop a point 100 m off POSTed to the
    page is refused with the test (the control socket's reply), the positions of the stop
    stay where the trailer stands, a point at the estimate is then taken, and the replay
    of the recording lists the refusal among its problems."""
    d = daemon_factory(
        '[source]\nkind = "fake"\npace = "realtime"\ninterval = 5.0\n'
        'stay = 6.0\n[navigation]\nstrategy = "smoother"\n'
    )
    first = d.pump(until=lambda t, m: t == "seg" and m["index"] == 1, timeout=60)
    d.pump(until=lambda t, m: t == "pos" and m["phase"] == "stopped", timeout=5)
    x, y, z = d.ctl.status()["position"]
    r = httpx.post(
        f"{d.web}/api/known-point", json={"name": "WRONG", "r": [x + 100, y, z]}, timeout=10.0
    )
    assert r.status_code == 200, r.text
    reply = r.json()
    assert reply["ok"] and not reply["accepted"], reply
    assert reply["detail"].startswith("WRONG: known point refused: 100.0"), reply
    assert "chi-square" in reply["detail"] and "known_point_gate" in reply["detail"], reply
    t_refused = d.pump(until=lambda t, m: t == "event" and m["kind"] == "known-point")["t"]
    problem = d.pump(until=lambda t, m: t == "event" and m["kind"] == "problem", timeout=5)
    assert "known point refused" in problem["detail"]
    d.pump(seconds=1.5)
    stay = [m for m in d.messages("pos") if m["t"] > t_refused and m["phase"] == "stopped"]
    assert len(stay) > 20
    speeds = [np.hypot(m["vx"], m["vy"]) for m in stay]
    assert max(speeds) < 0.05, max(speeds)
    moved = [np.hypot(m["northing"] - x, m["westing"] - y) for m in stay]
    assert max(moved) < 0.05, max(moved)
    x, y, z = d.ctl.status()["position"]
    good = d.ctl.request("known-point", name="HERE", r=[x + 0.01, y, z], sigma=0.01)
    assert good["ok"] and good["accepted"], good
    d.pump(until=lambda t, m: t == "seg" and m["index"] == 2, timeout=30)
    assert d.terminate() < 2.0 and d.proc.returncode == 0, d.output()
    (rec,) = [p for p in find_recordings(d.rec) if p.name == first["survey"]]
    s = summarize(rec)
    assert any(p.startswith("known point refused: 100.0") for p in s["problems"]), s["problems"]
