"""The streaming navigator: strategies, marks, bias correction, bad input."""

import math

import numpy as np
import pytest

from ins import strapdown
from ins.attitude import euler_from_quat
from ins.config import NavConfig
from ins.earth import Earth
from ins.marks import MarkError, Phase
from ins.navigator import Navigator, make_navigator
from ins.state import BG
from ins.zupt import correct_segment
from tests import motion

PAPER = NavConfig(strategy="stop-and-go")  # the paper's method


def survey(samples, marks, cfg, earth=None, split=None):
    nav = Navigator(cfg, earth)
    for kind, t in marks:
        nav.mark(kind, t)
    blocks, i = [], 0
    for n in split or [len(samples)]:
        blocks.append(nav.process(samples[i : i + n]).copy())
        i += n
    return nav, blocks


def stop_and_go_data(earth):
    """Align 5 s, move 100 m north and stop, stay 5 s, move 100 m more and stop."""

    def leg(s0):
        a, _ = motion.straight(10.0, 1.0, earth, s0=s0)
        b, _ = motion.straight(10.0, -1.0, earth, v0=10.0, t0=10.0, s0=s0 + 50.0)
        return np.vstack([a, b[1:]])

    samples = motion.chain(
        motion.rest(5.0, earth),
        leg(0.0),
        motion.rest(5.0, earth, at=(100.0, 0, 0)),
        leg(100.0),
        motion.rest(2.0, earth, at=(200.0, 0, 0)),
    )
    t = samples[:, 0]
    n0, n1 = 2501, 2501 + 10001
    marks = [
        ("go", t[n0]),
        ("stop", t[n1 - 1]),
        ("go", t[n1 + 2501]),
        ("stop", t[n1 + 2501 + 10001 - 1]),
    ]
    return samples, marks


def test_zupt_formula_by_hand():
    t = np.array([0.0, 1.0, 2.0, 4.0])
    vel = np.array([[0.0, 0, 0], [1.0, 0, 0], [1.5, 0, 0], [0.4, 0, 0]])
    pos = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.8, 0, 0], [4.0, 0, 0]])
    p, v, vn = correct_segment(t, pos, vel)
    assert vn[0] == pytest.approx(0.4)
    # v(t) - v_n (t - t0)/(T - t0): at t=2 the drift removed is 0.4 * 2/4 = 0.2
    assert v[:, 0] == pytest.approx([0.0, 0.9, 1.3, 0.0])
    # r(t) - v_n (t - t0)^2 / (2 (T - t0)): at t=4, 0.4 * 16 / 8 = 0.8
    assert p[:, 0] == pytest.approx([0.0, 0.45, 1.6, 3.2])


def test_batch_split_is_bit_exact():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    cfg = PAPER
    _, whole = survey(samples, marks, cfg, earth)
    rng = np.random.default_rng(7)
    for _ in range(3):
        split, left = [], len(samples)
        while left:
            split.append(min(left, int(rng.choice([1, 2, 7, 50, 333, 4000, 100_000]))))
            left -= split[-1]
        _, parts = survey(samples, marks, cfg, earth, split)
        assert np.array_equal(np.vstack([p.pos for p in parts]), whole[0].pos)
        assert np.array_equal(np.concatenate([p.phase for p in parts]), whole[0].phase)


def test_stop_and_go_segments_and_phases():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    nav, (st,) = survey(samples, marks, PAPER, earth)
    segs = nav.pop_segments()
    assert [s.index for s in segs] == [1, 2]
    assert st.phase[0] == Phase.ALIGN and st.phase[3000] == Phase.MOVING
    assert st.phase[-1] == Phase.STOPPED
    assert st.segment.max() == 2
    # perfect sensors: each leg is 100 m north, ZUPT removes (almost) nothing
    assert nav.position == pytest.approx([200.0, 0.0, 0.0], abs=1e-4)
    # (this motion's acceleration steps from +1 to -1 m/s^2 between two samples,
    # which the trapezoid cannot know: one sample's worth of velocity, 2 mm/s)
    assert np.linalg.norm(segs[0].v_drift) < 2.5e-3
    # the stay is really held still
    stay = st.phase == Phase.STOPPED
    assert np.abs(st.vel[stay]).max() == 0.0


def test_late_stop_mark_gives_the_same_segment():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    _, _ = survey(samples, marks, PAPER, earth)
    ref = Navigator(PAPER, earth)
    for m in marks:
        ref.mark(*m)
    ref.process(samples)
    late = Navigator(PAPER, earth)
    late.mark(*marks[0])
    stop_i = int(np.searchsorted(samples[:, 0], marks[1][1])) + 300  # pressed 0.6 s late
    late.process(samples[:stop_i])
    late.mark(*marks[1])
    for m in marks[2:]:
        late.mark(*m)
    late.process(samples[stop_i:])
    a, b = ref.pop_segments(), late.pop_segments()
    assert np.array_equal(a[0].pos, b[0].pos) and np.array_equal(a[1].pos, b[1].pos)
    assert np.array_equal(ref.position, late.position)


def test_inconsistent_marks_are_refused():
    nav = Navigator()
    nav.mark("stop", 0.9)  # while aligning: the standstill starts again there (no error)
    assert nav.expected_mark == "go"
    nav.mark("go", 1.0)
    with pytest.raises(MarkError, match="go without a stop"):
        nav.mark("go", 2.0)
    with pytest.raises(MarkError, match="before the previous mark"):
        nav.mark("stop", 0.5)
    with pytest.raises(MarkError, match="kind"):
        nav.mark("halt", 3.0)
    nav.process(motion.rest(2.0, nav.earth, t0=0.5))
    nav.mark("stop", 2.2)
    with pytest.raises(MarkError, match="stop without a go"):
        nav.mark("stop", 2.3)
    with pytest.raises(MarkError, match="before the first sample"):
        nav.mark("go", 0.1)


def test_bad_samples_are_flagged_not_integrated():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    bad = samples.copy()
    bad[3000, 2] = np.nan
    bad[3100, 0] = bad[3099, 0]  # time stands still
    bad[3200, 5] = np.inf
    _, (good,) = survey(samples, marks, PAPER, earth)
    nav, (st,) = survey(bad, marks, PAPER, earth)
    assert st.flags[3000] & strapdown.FLAG_REJECTED
    assert st.flags[3100] & strapdown.FLAG_BACKWARDS
    assert st.flags[3200] & strapdown.FLAG_REJECTED
    assert nav.counts["rejected"] == 3
    assert np.isfinite(st.pos).all()
    # skipping three samples of smooth motion costs well under a millimetre
    assert np.abs(st.pos[-1] - good.pos[-1]).max() < 1e-3
    assert st.valid.all()


def test_gap_while_moving_invalidates_until_the_next_stop():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    holed = np.delete(samples, np.s_[3000:3100], axis=0)  # 0.2 s lost while moving
    nav, (st,) = survey(holed, marks, PAPER, earth)
    assert nav.counts["gaps"] == 1
    assert st.valid[2999] and not st.valid[3000]
    seg1_end = int(np.searchsorted(holed[:, 0], marks[1][1]))
    assert not st.valid[seg1_end - 1] and st.valid[seg1_end + 1]
    assert not nav.pop_segments()[0].valid


def naive_earth():
    """An implementation that forgets the Earth turns: no Earth rate anywhere."""

    class NoRotation(Earth):
        def __post_init__(self):
            super().__post_init__()
            object.__setattr__(self, "omega", np.zeros(3))

    return NoRotation()


def test_earth_rate_matters_after_a_90_degree_turn():
    """Perfect gyros, a 90 degree turn, then 60 s free inertial: forgetting the Earth
    rate (bias taken as the raw mean at rest) costs metres; modelling it, nothing."""
    earth = Earth()
    samples = motion.chain(
        motion.rest(10.0, earth),
        motion.spin(5.0, math.pi / 2, earth),
        motion.rest(60.0, earth, yaw=math.pi / 2),
    )
    marks = [("go", samples[5001, 0])]
    cfg = NavConfig(strategy="nonstop", gravity="normal")
    ours, _ = survey(samples, marks, cfg, earth)
    naive, _ = survey(samples, marks, cfg, naive_earth())
    assert np.linalg.norm(ours.position) < 1e-3
    assert np.linalg.norm(naive.position) > 3.0


def test_bias_correction_removes_a_constant_bias():
    """Gyro biases and the vertical accelerometer's are observable at rest and must
    go. (A horizontal accelerometer bias at rest looks exactly like a tilt: leveling
    absorbs it, and it returns only as a small error while accelerating.)"""
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    biased = samples.copy()
    biased[:, 3] += -0.002  # the paper's z accelerometer bias
    biased[:, 4:7] += np.radians([0.053, 0.018, 0.004])  # and its FOG biases
    with_bc, _ = survey(biased, marks, PAPER.replace(bias_correction=True), earth)
    without, _ = survey(biased, marks, PAPER.replace(bias_correction=False), earth)
    truth = np.array([200.0, 0.0, 0.0])
    err_with = np.linalg.norm(with_bc.position - truth)
    err_without = np.linalg.norm(without.position - truth)
    assert err_with < 0.005
    assert err_without > 100 * err_with
    assert with_bc.bias[BG] == pytest.approx(np.radians([0.053, 0.018, 0.004]), abs=1e-9)


def test_relevel_at_a_stop_takes_the_new_tilt_and_keeps_the_heading():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    nav = Navigator(PAPER, earth)
    for m in marks[:2]:
        nav.mark(*m)
    n_stop = int(np.searchsorted(samples[:, 0], marks[1][1])) + 1
    nav.process(samples[:n_stop])
    assert not nav.relevel()  # nothing at rest yet
    # during the stay someone props the trailer up: 2 degrees nose up
    tilted = motion.rest(2.0, earth, pitch=math.radians(2.0), at=(100.0, 0, 0))
    tilted[:, 0] += samples[n_stop, 0] - tilted[0, 0]
    nav.process(tilted)
    assert nav.relevel()
    roll, pitch, yaw = euler_from_quat(nav.quaternion)
    assert pitch == pytest.approx(math.radians(2.0), abs=1e-6)
    # (the detector sees the step as motion for a window, 0.05 s, where the attitude
    # follows the gyros: the Earth rate in the other tilt, 1e-7 rad of heading)
    assert yaw == pytest.approx(0.0, abs=1e-6)


def test_a_refused_relevel_says_why_truly():
    """The smoother was refused at every stop as "not at rest long enough (or moving)"."""
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    n_stop = int(np.searchsorted(samples[:, 0], marks[1][1])) + 1
    for cfg in (PAPER, NavConfig(strategy="smoother")):
        nav = Navigator(cfg, earth)
        for m in marks[:2]:
            nav.mark(*m)
        nav.process(samples[:100])
        assert nav.relevel_refusal().startswith("not at rest long enough: 0.20 s")
        assert not nav.relevel()
        k_go = int(np.searchsorted(samples[:, 0], marks[0][1]))
        nav.process(samples[100 : k_go - 1])
        assert nav.relevel_refusal() == "" and nav.relevel()  # aligning, long enough
        k = k_go + 200
        nav.process(samples[k_go - 1 : k])
        assert nav.relevel_refusal().startswith("moving") and not nav.relevel()
        nav.process(samples[k : n_stop + 1000])
        assert nav.phase == Phase.STOPPED
        if cfg is PAPER:
            assert nav.relevel_refusal() == "" and nav.relevel()
        else:
            assert "levels the attitude itself at every stop" in nav.relevel_refusal()
            assert not nav.relevel()


def test_the_stop_sample_shows_the_corrected_end_of_its_segment():
    earth = Earth()
    samples, marks = stop_and_go_data(earth)
    biased = samples.copy()
    biased[:, 1] += 0.003  # drift for the ZUPT to remove
    nav, (st,) = survey(biased, marks, PAPER.replace(bias_correction=False), earth)
    seg = nav.pop_segments()[0]
    k = int(np.searchsorted(st.t, marks[1][1] - 1e-9))
    assert np.linalg.norm(seg.v_drift) > 1e-3
    assert np.array_equal(st.pos[k], seg.pos[-1])
    assert st.phase[k] == Phase.STOPPED and not st.vel[k].any()
    assert st.phase[k - 1] == Phase.MOVING


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother"])
def test_a_standstill_that_is_not_gravity_fails_the_alignment_loudly(strategy):
    """Dead accelerometers (0 m/s^2 at rest): no level, no |g| from it, no crash; the
    survey is flagged invalid and says why, after its stop too."""
    nav = make_navigator(NavConfig(strategy=strategy))
    s = np.zeros((6000, 7))
    s[:, 0] = np.arange(6000) / 500.0
    nav.mark("go", 4.0)
    nav.mark("stop", 8.0)
    out = nav.process(s)
    assert any("alignment" in p and "not gravity" in p for p in nav.problems), nav.problems
    # judged at the go, when the standstill is over: from there on, nothing is valid
    assert not out.valid[out.t >= 4.0].any() and out.valid[out.t < 3.0].all()
    assert np.isfinite(out.pos).all()
