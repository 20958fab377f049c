"""Motion profile: stops at the right distances, stays exactly as long as asked,
smooth ramps, true marks at the moments motion starts and ends."""

import numpy as np
import pytest

from hal.sim.profile import Profile


def _pairs(marks):
    kinds = [k for k, _ in marks]
    assert kinds == ["go", "stop"] * (len(marks) // 2)
    return [(marks[i][1], marks[i + 1][1]) for i in range(0, len(marks), 2)]


def test_stops_every_interval_and_stays_exactly():
    p = Profile(164.2, speed=1.4, interval=10.0, stay=5.0, align=10.0, final_stay=7.0)
    segs = _pairs(p.marks)
    assert len(segs) == 17  # 16 stops at 10..160 m, then the end
    assert segs[0][0] == 10.0  # first go after the alignment standstill
    stops = np.array([b for _, b in segs])
    st = p.evaluate(stops)
    np.testing.assert_allclose(st.s, list(np.arange(10.0, 161.0, 10.0)) + [164.2], atol=1e-12)
    assert np.all(st.s_dot == 0.0)
    # the stay between a stop and the next go is exactly 5 s
    np.testing.assert_allclose([segs[i + 1][0] - segs[i][1] for i in range(16)], 5.0, atol=1e-12)
    assert p.duration == pytest.approx(segs[-1][1] + 7.0, abs=1e-12)
    # still during every stay, moving strictly between go and stop
    for (_, stop), (go, _) in zip(segs[:-1], segs[1:], strict=True):
        t = np.linspace(stop, go, 101)
        e = p.evaluate(t)
        assert np.all(e.s_dot == 0) and np.all(e.s == e.s[0]) and not e.moving.any()
    for go, stop in segs:
        assert p.evaluate(np.linspace(go, stop, 103)[1:-1]).moving.all()


def test_nonstop_has_one_segment_at_cruise_speed():
    p = Profile(164.2, speed=1.4, interval=None)
    ((go, stop),) = _pairs(p.marks)
    t = np.linspace(go, stop, 20001)
    e = p.evaluate(t)
    assert e.s_dot.max() == pytest.approx(1.4, abs=1e-12)
    assert e.s[-1] == pytest.approx(164.2, abs=1e-12)
    assert np.all(np.diff(e.s) >= 0)


def test_ramps_are_smooth_and_consistent():
    p = Profile(30.0, speed=1.4, interval=10.0, a_peak=0.8)
    t = np.linspace(0, p.duration, 400001)
    dt = t[1] - t[0]
    e = p.evaluate(t)
    # derivatives integrate back (trapezoid): ṡ from s̈ and s from ṡ
    np.testing.assert_allclose(
        np.concatenate([[0], np.cumsum((e.s_ddot[1:] + e.s_ddot[:-1]) / 2 * dt)]),
        e.s_dot,
        atol=1e-6,
    )
    np.testing.assert_allclose(
        np.concatenate([[0], np.cumsum((e.s_dot[1:] + e.s_dot[:-1]) / 2 * dt)]), e.s, atol=1e-6
    )
    # continuous acceleration (no steps), bounded by a_peak
    assert np.max(np.abs(e.s_ddot)) <= 0.8 + 1e-12
    assert np.max(np.abs(np.diff(e.s_ddot))) < 1e-3


def test_short_segments_lower_the_speed():
    p = Profile(9.0, speed=2.7, interval=3.0, a_peak=0.8)
    assert len(_pairs(p.marks)) == 3
    e = p.evaluate(np.linspace(0, p.duration, 100001))
    assert e.s_dot.max() < 2.7
    assert np.max(np.abs(e.s_ddot)) <= 0.8 + 1e-12
    np.testing.assert_allclose(
        p.evaluate([m[1] for m in p.marks if m[0] == "stop"]).s, [3.0, 6.0, 9.0], atol=1e-12
    )


def test_uniform_stops_divide_the_route_equally():
    p = Profile(164.0, interval=10.0, uniform=True)
    np.testing.assert_allclose(np.diff(np.concatenate([[0], p.stops, [164.0]])), 164.0 / 16)


@pytest.mark.parametrize("kw", [{"speed": 0}, {"interval": -1.0}, {"stay": -1.0}])
def test_bad_profile_raises(kw):
    with pytest.raises(ValueError):
        Profile(100.0, **kw)
