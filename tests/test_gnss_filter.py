"""GNSS fixes in the filter (strategy "smoother"): position and velocity updates of the
antenna with its lever arm, the innovation gate, the smoother's pass over them, and the
paper's method ignoring them (docs/gnss.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from daq.post.simulation import stream_survey
from hal.scenario import Scenario
from ins.config import NavConfig, Strategy

ARM = (0.3, 0.0, 1.2)
GYRO = "vibration"  # the ENV-05A: the inertial survey drifts metres, the aided one not


class Track:
    """A sink: time, live and final horizontal positions and the truth's."""

    def __init__(self):
        self.parts = []

    def rows(self, done, truth):
        st = done.states
        self.parts.append(np.column_stack([st.t, st.pos[:, :2], done.pos[:, :2], truth[:, :2]]))

    def errors(self):
        a = np.concatenate(self.parts)
        return a[:, 0], np.hypot(*(a[:, 1:3] - a[:, 5:7]).T), np.hypot(*(a[:, 3:5] - a[:, 5:7]).T)


def _survey(
    gnss=True,
    strategy=Strategy.SMOOTHER,
    quality="rtk-fixed",
    outages=((40.0, 60.0),),
    jump=None,
    **nav,
):
    track = Track()
    cfg = NavConfig(strategy=strategy, max_history=300.0, **nav)
    g = None
    if gnss:
        g = {"quality": quality, "rate_hz": 1.0, "lever_arm": ARM, "outages": list(outages)}
    if jump is not None:
        import daq.post.gnssfile as gf

        real = gf.FileFixes.aids

        def aids(self):  # one fix 50 m off to the north: a multipath jump
            k = jump
            f = self.fixes[k]
            self.fixes[k] = f.with_(lat=f.lat + 50.0 / 111_000.0)
            return real(self)

        gf.FileFixes.aids, restore = aids, real
    try:
        _, _, fig = stream_survey(cfg, Scenario(seed=2, gyro=GYRO), gnss=g, sinks=[track])
    finally:
        if jump is not None:
            gf.FileFixes.aids = restore
    return fig, track


@pytest.fixture(scope="module")
def aided():
    return _survey()


@pytest.fixture(scope="module")
def unaided():
    return _survey(gnss=False)


def test_rtk_fixes_bound_the_survey_far_below_the_inertial_one(aided, unaided):
    fig, track = aided
    t, live, final = track.errors()
    assert fig["gnss"]["used"] > 80 and fig["gnss"]["gated"] == 0
    # the paper route (164 m) with a 60 m outage: the end among the fixes again
    # (measured: 0.026 m against 0.155 m; the live states' largest 0.80 m against 1.20 m)
    _, live0, final0 = unaided[1].errors()
    assert final[-1] < 0.06 and final[-1] < final0[-1] / 4
    assert final.max() < final0.max() / 3
    # the honest sigma: the end within 3 of its own
    assert fig["eps_h"] < 3 * fig["sigma_h"] + 0.01


def test_the_smoother_spreads_the_fixes_after_the_outage_back_over_it(aided):
    fig, track = aided
    ep = fig["_gnss"]
    t0, t1 = ep.t[~ep.ok].min(), ep.t[~ep.ok].max()
    t, live, final = track.errors()
    inside = (t >= t0) & (t <= t1)
    # the live filter drifts in the outage (0.80 m); the backward pass from the fixes
    # after it ties both ends (0.08 m; the stops' alone leave 0.43 m: the unaided one)
    assert final[inside].max() < 0.2 * live[inside].max()
    assert final[inside].max() < 0.15


def test_a_multipath_jump_of_50_m_is_gated_and_counted():
    fig, track = _survey(outages=(), jump=20)
    g = fig["gnss"]
    assert g["gated"] == 1 and g["used"] == g["fixes"] - 1
    t, live, final = track.errors()
    assert live.max() < 0.15  # not one sample pulled towards it


def test_the_papers_method_ignores_the_fixes_and_says_so_once():
    fig, track = _survey(strategy=Strategy.STOP_AND_GO)
    g = fig["gnss"]
    assert g["used"] == 0 and g["not_used"] == g["fixes"]
    said = [p for p in fig["problems"] if "not used by strategy 'stop-and-go'" in p]
    assert len(said) == 1


def test_the_fixes_give_the_start_where_the_origin_is_elsewhere():
    # every fix 5 m east of where it is (an origin 5 m off): the start follows them
    from daq.post import gnssfile as gf

    real = gf.FileFixes.aids

    def aids(self):
        self.fixes = [
            f.with_(lon=f.lon + 5.0 / (111_320.0 * math.cos(math.radians(f.lat))))
            for f in self.fixes
        ]
        return real(self)

    gf.FileFixes.aids = aids
    try:
        track = Track()
        _, _, fig = stream_survey(
            NavConfig(),
            Scenario(seed=2),
            gnss={"quality": "rtk-fixed", "lever_arm": ARM},
            sinks=[track],
        )
    finally:
        gf.FileFixes.aids = real
    a = np.concatenate(track.parts)
    off = a[:, 3:5] - a[:, 5:7]  # final minus truth: 5 m east is -5 m in Y (west)
    np.testing.assert_allclose(np.median(off, axis=0), [0.0, -5.0], atol=0.05)
    assert fig["gnss"]["gated"] == 0


def test_a_fix_is_a_measurement_of_the_antenna_with_the_attitude_error():
    """H of a position row: the lever arm's attitude term, -[(C l) x]; z the antenna's
    predicted position minus the fix."""
    from ins.measurements import Gnss
    from ins.state import DR0, DV0, NX, PHI0, R0, STATE_SIZE, V0, T

    g = Gnss()
    st = np.zeros(STATE_SIZE)
    st[T] = 10.0
    st[V0] = 1.0
    c = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # heading 90 deg
    arm = np.array([0.3, 0.0, 1.2])
    g.set(
        10.0,
        st[R0 : R0 + 3],
        st[V0 : V0 + 3],
        [0.0, 0.3, 1.2],
        [1e-4] * 3,
        [1.0, 0.0, 0.0],
        [4e-4] * 3,
        arm,
    )
    H, z, r = np.zeros((6, NX)), np.zeros(6), np.zeros(6)
    assert g.predict(st, c, np.zeros(3), H, z, r) == 6
    np.testing.assert_allclose(z, 0.0, atol=1e-12)  # C l = (0, 0.3, 1.2)
    np.testing.assert_allclose(H[0, DR0 : DR0 + 3], [1, 0, 0])
    cl = c @ arm
    skew = np.array([[0, -cl[2], cl[1]], [cl[2], 0, -cl[0]], [-cl[1], cl[0], 0]])
    np.testing.assert_allclose(H[:3, PHI0 : PHI0 + 3], -skew, atol=1e-12)
    np.testing.assert_allclose(H[3:, DV0 : DV0 + 3], np.eye(3))
    np.testing.assert_allclose(r, [1e-4] * 3 + [4e-4] * 3)


def test_without_marks_the_fixes_carry_the_survey_in_bounded_segments():
    """No button at all: the survey goes when the data moves (the fixes taken while it
    stood), and the smoother's segments end at the first fix segment_max_s after the
    last, not at stops."""
    from ins.navigator import fatal_problem

    track, spans = Track(), []

    class Segments:
        def rows(self, done, truth):
            pass

        def segment(self, seg):
            spans.append((seg.index, seg.t[0], seg.t[-1]))

    _, _, fig = stream_survey(
        NavConfig(segment_max_s=30.0),
        Scenario(interval=None, seed=2),
        gnss={"quality": "rtk-fixed", "lever_arm": ARM},
        sinks=[track, Segments()],
        marks=[],
    )
    assert fatal_problem(fig["problems"]) is None
    assert any(p.startswith("go at t=9.5") and "no go marked" in p for p in fig["problems"])
    idx = sorted({i for i, _, _ in spans})
    assert len(idx) >= 4 and idx == list(range(1, len(idx) + 1))
    for i in idx[:-1]:
        t0 = min(a for k, a, _ in spans if k == i)
        t1 = max(b for k, _, b in spans if k == i)
        assert 30.0 <= t1 - t0 <= 31.5  # the first fix 30 s on
    t, live, final = track.errors()
    assert final[t > 10.0].max() < 0.1 and fig["gnss"]["gated"] == 0


def test_without_marks_or_fixes_a_moving_survey_is_still_none():
    from ins.navigator import fatal_problem

    _, _, fig = stream_survey(NavConfig(), Scenario(interval=None, seed=2), marks=[])
    assert fatal_problem(fig["problems"]).startswith("no go marked")


def test_insd_experiment_gnss_prints_the_targets_table(tmp_path, capsys):
    import json

    from daq.cli import main

    assert main(["experiment", "gnss", "--seeds", "1", "--quiet", "--out", str(tmp_path)]) == 0
    table = capsys.readouterr().out
    assert "| rtk-fixed | 155 |" in table and "| 120 | 168 |" in table
    rows = json.loads((tmp_path / "rows.json").read_text())
    fog = {r["quality"]: r for r in rows if r["case"] == "fog"}
    # RTK before and after a 100 m outage: the smoother ties it to a decimetre
    assert fog["rtk-fixed"]["final_max"] < 0.1 < fog["rtk-fixed"]["live_max"] < 0.5
    assert fog["gps"]["final_max"] > fog["rtk-fixed"]["final_max"]
    assert (tmp_path / "summary.md").read_text().startswith("GNSS outage study")


def test_a_survey_that_starts_rolling_aligns_in_motion_on_the_gnss_track():
    """No standstill, no marks, and the configured heading 90 deg off: levelled from the
    accelerometers less the fixes' change of velocity, the heading from the track once
    the speed allows (its sigma the Doppler's over the speed), the biases not from
    rest; RTK fixes then carry it."""
    import re

    track = Track()
    _, _, fig = stream_survey(
        NavConfig(heading=90.0),
        Scenario(interval=None, align=0.0, seed=2),
        gnss={"quality": "rtk-fixed", "lever_arm": ARM},
        sinks=[track],
        marks=[],
    )
    (said,) = [p for p in fig["problems"] if p.startswith("alignment in motion at t=")]
    heading, sigma = map(
        float, re.search(r"heading ([\d.]+) deg .*1-sigma ([\d.]+) deg", said).groups()
    )
    truth = 0.0  # the paper route starts heading north
    err = (heading - truth + 180.0) % 360.0 - 180.0
    assert abs(err) < 3 * sigma and sigma < 3.0
    t, live, final = track.errors()
    assert fig["gnss"]["gated"] == 0
    assert final[t > 5.0].max() < 0.1 and live[t > 5.0].max() < 0.4


def test_alignment_in_motion_waits_for_rtk_grade_fixes():
    from ins.navigator import fatal_problem

    _, _, fig = stream_survey(
        NavConfig(),
        Scenario(interval=None, align=0.0, seed=2),
        gnss={"quality": "gps", "lever_arm": ARM},
        marks=[],
    )
    assert any(p.startswith("alignment in motion needs RTK-grade") for p in fig["problems"])
    assert fatal_problem(fig["problems"]).startswith("no go marked")


def _rolling_through(outage_m: float, bounded: bool, monkeypatch):
    """The trailer rolling through the paper route with no stop, RTK at 1 Hz, an outage
    ``outage_m`` long 30 m in; max_history 15 s, segment_max_s 10 s. Returns the
    final positions, the segments as published (index, first t, last t), the span of
    history the smoother held (s) at each second, and the outage's (start, end) s."""
    from ins.strategies.smoothing import FilterSmoother

    if not bounded:  # the smoother as it was: the outage's history all held
        monkeypatch.setattr(FilterSmoother, "_outage_cut_from", lambda self: math.inf)
    track, spans, held = Track(), [], []

    class Segments:
        def rows(self, done, truth):
            pass

        def segment(self, seg):
            spans.append((seg.index, seg.t[0], seg.t[-1]))

    def look(nav):
        ep = nav.strategy.epochs
        if ep.n:
            held.append((nav.t_last, ep.t[ep.n - 1] - ep.t[0]))

    _, _, fig = stream_survey(
        NavConfig(max_history=15.0, segment_max_s=10.0),
        Scenario(interval=None, seed=2),
        gnss={"quality": "rtk-fixed", "lever_arm": ARM, "outages": [(30.0, outage_m)]},
        sinks=[track, Segments()],
        probes=[(t, look) for t in np.arange(12.0, 135.0, 1.0)],
    )
    monkeypatch.undo()
    ep = fig["_gnss"]
    out = ep.t[~ep.ok]
    assert fig["gnss"]["gated"] == 0 and fig["gnss"]["used"] > 40
    return np.concatenate(track.parts), spans, np.array(held), (out[0], out[-1] + 1.0)


def test_a_long_outage_without_stops_holds_a_bounded_history(monkeypatch):
    """71 s without fixes or stops: once the history held spans max_history +
    segment_max_s (25 s), a segment ends every segment_max_s (10 s) in the outage, so the
    smoother holds at most about max_history + 2 segment_max_s plus the first such
    segment (not the outage); when fixes return the re-smoothing republishes the
    segments ending within max_history of the last end in the outage, the earlier ones
    keeping the smoothing they had."""
    a, spans, held, (t0, t1) = _rolling_through(100.0, True, monkeypatch)
    b, spans_b, held_b, _ = _rolling_through(100.0, False, monkeypatch)
    assert t1 - t0 > 70.0
    inside = (held[:, 0] > t0) & (held[:, 0] < t1 + 10.0)
    assert held_b[inside, 1].max() > t1 - t0  # as it was: the whole outage held
    # the epochs are compacted once an eighth of them is droppable
    assert held[inside, 1].max() <= (2 * 15.0 + 2 * 10.0) * 8 / 7 + 1.0
    # segments ending in the outage (not at a fix: there is none), the first 25 s after
    # the last before it, then every 10 s
    ends = sorted({round(e, 2) for _, _, e in spans if t0 + 1.0 < e < t1 - 1.0})
    before = max(e for _, _, e in spans if e < t0)
    assert len(ends) == 5 and 25.0 <= ends[0] - before <= 25.1, (before, ends)
    assert np.all(np.abs(np.diff(ends) - 10.0) < 0.05), ends
    assert not [e for _, _, e in spans_b if t0 + 1.0 < e < t1 - 1.0]
    # the return's re-smoothing republishes the segments ending within max_history of
    # the last end in the outage, whole; the earlier ones keep their own smoothing
    seen, again = set(), []
    for i, s, e in spans:
        if i in seen:
            again.append((round(s, 2), round(e, 2)))
        seen.add(i)
    assert again and again[0][1] > ends[-1] - 15.0 and again[0][0] <= ends[-1] - 15.0
    assert min(s for s, _ in again) > t0
    # the same fixes, the same filter: the live states are the same bits; where the
    # re-smoothing reached, the smoothed track is near the unbounded one's; before, the
    # price: smoothed without the fixes after the outage (1.5 m against 0.1 m here)
    assert np.array_equal(a[:, :3], b[:, :3])

    def err(x, lo, hi):
        k = (x[:, 0] > lo) & (x[:, 0] < hi)
        return np.hypot(*(x[k, 3:5] - x[k, 5:7]).T).max()

    assert abs(err(a, again[0][0], t1) - err(b, again[0][0], t1)) < 0.2
    assert err(a, t0, again[0][0]) > 5 * err(b, t0, again[0][0])
    assert err(a, t1, 135.0) == pytest.approx(err(b, t1, 135.0), abs=0.02)


def test_an_outage_shorter_than_max_history_is_smoothed_as_before(monkeypatch):
    a, spans, _, _ = _rolling_through(12.0, True, monkeypatch)
    b, spans_b, _, _ = _rolling_through(12.0, False, monkeypatch)
    assert spans == spans_b and np.array_equal(a, b)
