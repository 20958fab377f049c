"""Never a silently wrong position: a short alignment, no stop found, marks kept in
order, strict JSON, absurd samples."""

import itertools
import json
import math

import numpy as np
import pytest

from daq.cli import main
from daq.strictjson import dumps, strict
from ins.config import NavConfig
from ins.earth import Earth
from ins.imupresets import preset_spec
from ins.marks import Phase
from ins.navigator import Navigator
from ins.stationarity import NoStopError, refine_marks
from ins.survey import run_survey
from tests import motion
from tests.test_stays import leg


def short_alignment(earth, align=0.4):
    blocks = [
        motion.rest(align, earth),
        leg(earth, 0.0, 0.0),
        motion.rest(2.0, earth, at=(100.0, 0, 0)),
    ]
    samples = motion.chain(*blocks)
    n = np.cumsum([b.shape[0] for b in blocks])
    t = samples[:, 0]
    return samples, [("go", t[n[0]]), ("stop", t[n[1] - 1])]


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother", "nonstop"])
def test_a_too_short_alignment_fails_with_invalid_positions(strategy):
    earth = Earth()
    samples, marks = short_alignment(earth)
    nav = Navigator(NavConfig(strategy=strategy), earth)
    for m in marks:
        nav.mark(*m)
    st = nav.process(samples)
    nav.finish()
    assert nav.problems[0] == (
        f"alignment: 0.40 s of standstill (201 samples) before the go at t={marks[0][1]:.3f}"
        " s, under align_min (1 s): positions invalid"
    )
    after = st.phase != Phase.ALIGN
    assert after.any() and not st.valid[after].any()
    assert all(not s.valid for s in nav.pop_segments())


def test_an_alignment_long_enough_is_valid():
    earth = Earth()
    samples, marks = short_alignment(earth, align=1.2)
    nav = Navigator(NavConfig(strategy="stop-and-go"), earth)
    for m in marks:
        nav.mark(*m)
    st = nav.process(samples)
    assert not nav.problems and st.valid.all()


def write_samples(path, samples, marks=()):
    mark = np.full(samples.shape[0], "", dtype=object)
    for kind, t in marks:
        mark[int(np.searchsorted(samples[:, 0], t - 1e-9))] = kind
    with open(path, "w") as f:
        f.write("t,ax,ay,az,gx,gy,gz,mark\n")
        for row, m in zip(samples, mark, strict=True):
            f.write(",".join(repr(float(v)) for v in row) + f",{m}\n")


def test_replay_of_a_too_short_alignment_is_exit_2_naming_the_time(tmp_path, capsys):
    earth = Earth()
    samples, marks = short_alignment(earth)
    write_samples(tmp_path / "s.csv", samples, marks)
    assert main(["replay", str(tmp_path / "s.csv"), "--json"]) == 2
    err = capsys.readouterr().err
    assert err == (
        "insd replay: alignment: 0.40 s of standstill (201 samples) before the go "
        f"at t={marks[0][1]:.3f} s, under align_min (1 s): positions invalid\n"
    )
    assert main(["replay", str(tmp_path / "s.csv"), "--align-min", "0.3"]) == 0


def vibrating(samples, a, b):
    """Samples ``a:b`` shaken as a wheel shakes a cart: 0.5 m/s^2 at 13 Hz, vertical
    (the detector sees motion by it; perfect sensors at constant acceleration look
    still)."""
    out = samples.copy()
    out[a:b, 3] += 0.5 * np.sin(2 * np.pi * 13.0 * out[a:b, 0])
    return out


def moving_without_stop(earth):
    """Align 5 s, then 30 s of driving that never stops."""
    a, _ = motion.straight(30.0, 0.3, earth)
    samples = motion.chain(motion.rest(5.0, earth), a)
    return vibrating(samples, 2501, samples.shape[0])


def test_auto_marks_finding_no_stop_on_moving_data_is_an_error():
    earth = Earth()
    samples = moving_without_stop(earth)
    with pytest.raises(NoStopError) as e:
        run_survey(samples, "auto", NavConfig(), earth)
    msg = str(e.value)
    assert msg.startswith(
        "no stop found; the detector saw 14 % of 35.0 s still, its "
        "longest rest 5.00 s (a stop needs 1 s after 0.5 s of motion); "
    )
    assert msg.endswith(
        "against the threshold 11.7 (window 25 samples): mark the stops, or "
        "set navigation.detector_threshold"
    )


def test_replay_marks_auto_without_a_stop_is_exit_2(tmp_path, capsys):
    write_samples(tmp_path / "m.csv", moving_without_stop(Earth()))
    assert main(["replay", str(tmp_path / "m.csv"), "--marks", "auto"]) == 2
    assert capsys.readouterr().err.startswith("insd replay: no stop found; the detector saw ")


def test_refinement_never_reorders_marks():
    # a stop pressed 0.5 s before the cart stops and a go 0.3 s after that press: the
    # stop refined to the rest would pass the go, so it stays as pressed, and the go
    # (whose motion the data shows before the stop) too
    earth = Earth()
    blocks = [
        motion.rest(5.0, earth),
        leg(earth, 0.0, 0.0),
        motion.rest(3.0, earth, at=(100.0, 0, 0)),
    ]
    samples = motion.chain(*blocks)
    n = np.cumsum([b.shape[0] for b in blocks])
    samples = vibrating(samples, n[0], n[1])
    t = samples[:, 0]
    t_rest = t[n[1]]
    pressed = [("go", t[n[0]]), ("stop", t_rest - 0.5), ("go", t_rest - 0.2)]
    out, notes = refine_marks(samples, pressed, NavConfig())
    assert out[1:] == [("stop", pytest.approx(t_rest - 0.5)), ("go", pytest.approx(t_rest - 0.2))]
    assert (
        f"stop mark at t={t_rest - 0.5:.3f} s: refinement would reorder the marks; kept "
        "as marked" in notes
    )
    # alone, the same stop is refined onto the rest
    alone, _ = refine_marks(samples, pressed[:2], NavConfig())
    assert alone[1][1] == pytest.approx(t_rest, abs=0.06)


def test_json_is_strict_with_the_reasons_in_problems():
    out = strict({"end": [1.0, math.nan], "eps": math.inf, "problems": ["x"]})
    assert out == {
        "end": [1.0, None],
        "eps": None,
        "problems": ["x", "end[1]: NaN, not a number: null", "eps: inf, not finite: null"],
    }
    text = dumps({"a": np.float64("nan")})

    def refuse(c):
        raise AssertionError(f"{c} in strict JSON")

    assert json.loads(text, parse_constant=refuse) == {
        "a": None,
        "problems": ["a: NaN, not a number: null"],
    }


@pytest.mark.parametrize("value", [1e308, -1e308, 5000.0])
def test_a_sample_beyond_the_range_is_rejected_like_a_nan(value):
    earth = Earth()
    samples, marks = short_alignment(earth, align=2.0)
    cfg = NavConfig(strategy="stop-and-go", imu=preset_spec("mems", "mems"))
    bad = samples.copy()
    k = int(np.searchsorted(samples[:, 0], marks[0][1])) + 1000  # moving
    bad[k, 4] = value  # rad/s: beyond the mems gyro's 2000 deg/s
    bad[k + 1, 1] = value if abs(value) > 1e4 else 1000.0  # m/s^2: beyond 16 g
    nan = samples.copy()
    nan[k, 4] = nan[k + 1, 1] = np.nan
    got, want = Navigator(cfg, earth), Navigator(cfg, earth)
    for nav in (got, want):
        for m in marks:
            nav.mark(*m)
    got.process(bad)
    want.process(nan)
    assert got.counts["rejected"] == want.counts["rejected"] == 2
    assert np.array_equal(got.position, want.position)
    assert np.isfinite(got.position).all()


def test_a_survey_that_moves_and_never_has_a_go_says_so_and_replay_exits_2(tmp_path, capsys):
    # a car recording moving from its first sample, no marks: it was replayed as zero
    # segments, end at (0, 0, 0), no problem, exit 0
    write_samples(tmp_path / "drive.csv", moving_without_stop(Earth()))
    assert main(["replay", str(tmp_path / "drive.csv"), "--json"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("insd replay: no go marked: the data moves from t=")
    assert (
        "no position was navigated: mark the stops and goes, use --marks auto, or give GNSS" in err
    )
    # standing still with no go is no problem: a box left on a table
    write_samples(tmp_path / "still.csv", motion.rest(20.0, Earth()))
    assert main(["replay", str(tmp_path / "still.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["problems"] == []


def test_auto_marks_come_in_order_even_where_rests_only_just_count():
    # rests a shade over the shortest stay, between short bursts of motion: each one's
    # settle and leave (the detector's lag) may cross; no mark may pass the one before
    from ins.stationarity import auto_marks

    earth = Earth()
    rng = np.random.default_rng(5)
    blocks, t0 = [motion.rest(3.0, earth)], 3.0
    for _ in range(12):
        blocks.append(motion.straight(0.6, rng.uniform(0.5, 2.0), earth, t0=t0)[0])
        t0 += 0.6
        d = rng.uniform(0.95, 1.3)
        blocks.append(motion.rest(d, earth, t0=t0))
        t0 += d
    samples = motion.chain(*blocks)
    moving = np.zeros(len(samples), bool)
    k = 0
    for i, b in enumerate(blocks):
        moving[k : k + len(b)] = i % 2 == 1
        k += len(b)
    samples[moving, 3] += 0.5 * np.sin(2 * np.pi * 13.0 * samples[moving, 0])
    marks = auto_marks(samples, NavConfig())
    times = [t for _, t in marks]
    assert times == sorted(times) and len(set(times)) == len(times)
    assert all(a != b for (a, _), (b, _) in itertools.pairwise(marks))  # go, stop, go, ...


def test_the_json_summary_carries_the_end_points_sigma_and_the_filters_consistency(capsys):
    assert main(["simulate", "--seed", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0 < out["sigma_h"] < 1.0 and 0 < out["sigma_v"] < 1.0
    assert out["nees_h"] == pytest.approx(out["eps_h"] ** 2 / out["sigma_h"] ** 2)
    c = out["consistency"]
    assert c["rows"] > 1000 and c["stays_beyond"] == 0 and c["dynamic_scale"] == 1.0


def test_a_smoother_whose_marks_are_late_says_its_stays_never_stood_still(capsys):
    # every mark 5 s late: each marked stay is the trailer driving on. The smoother was
    # silent (problems: []) with eps_h 13 m; it must say so, and not do worse than that
    assert main(["simulate", "--seed", "2", "--mark-error", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["eps_h"] < 20.0
    said = " ".join(out["problems"])
    assert "beyond the filter's spread" in said and "beyond 3 sigma" in said
    assert out["consistency"]["stays_beyond"] >= 5


@pytest.mark.parametrize("strategy", ["stop-and-go", "smoother"])
def test_a_survey_that_ends_moving_long_after_its_go_says_so(strategy):
    # a car from its stop, one go and no stop after: 77 km free-inertial with no problem
    earth = Earth()
    a, _ = motion.straight(40.0, 0.3, earth)
    samples = vibrating(motion.chain(motion.rest(5.0, earth), a), 2501, None)
    go = float(samples[2500, 0])
    res = run_survey(samples, [("go", go)], NavConfig(strategy=strategy), earth)
    ends = [p for p in res.problems if p.startswith("the survey ends moving")]
    assert ends == [
        f"the survey ends moving: no stop after the go at t={go:.3f} s, its last "
        "40.0 s were never closed by a stop (free-inertial error)"
    ]
    # closed by a stop: nothing to say
    samples, marks = short_alignment(earth, align=2.0)
    res = run_survey(samples, marks, NavConfig(strategy=strategy), earth)
    assert not [p for p in res.problems if p.startswith("the survey ends moving")]


def test_a_platform_that_slides_says_its_non_holonomic_constraint_does_not_hold():
    # a car's NHC innovations on a real drive were 22 times their variance, its end 28
    # sigma off, and nothing said so
    earth = Earth()
    a, _ = motion.straight(20.0, 0.5, earth)  # 0.05 g, as a car in a turn
    sideways = a.copy()
    sideways[:, [1, 2]] = a[:, [2, 1]]  # the same motion along body y: sliding
    for moving, says in ((sideways, True), (a, False)):
        samples = vibrating(motion.chain(motion.rest(5.0, earth), moving), 2501, None)
        res = run_survey(samples, [("go", float(samples[2500, 0]))], NavConfig(), earth)
        nhc = [p for p in res.problems if p.startswith("non-holonomic constraint: ")]
        assert len(nhc) == says, res.problems
    off = run_survey(samples, [("go", float(samples[2500, 0]))], NavConfig(nhc=False), earth)
    assert not [p for p in off.problems if p.startswith("non-holonomic")]
