"""Strategy "smoother": the error-state filter, its smoother and its covariance, on
the simulated trailer."""

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.sensors import accel_model, gyro_model, imu_spec
from ins import metrics
from ins.config import NavConfig, Strategy
from ins.imupresets import PAPER_IMU, preset_spec
from ins.navigator import make_navigator
from ins.state import BG, DBG
from ins.strategies import FilterSmoother
from ins.survey import run_survey

PAPER = NavConfig(strategy="stop-and-go")  # the paper's method


def smoother_cfg(sim, **kw):
    return NavConfig(strategy="smoother", imu=imu_spec(sim.accel, sim.gyro), **kw)


def end_error(sim, r):
    k = r.end_index(sim.marks)
    return metrics.eps_h(r.corrected[k], sim.truth.r[k]), k


def test_the_default_imu_is_the_study_sensors_so_a_replay_filters_as_the_simulation():
    # a CSV or recording carries no sensor model: the replay's filter takes the defaults
    assert NavConfig().imu == PAPER_IMU == preset_spec("ja5v", "fog")
    assert PAPER_IMU == imu_spec(accel_model("ja5v"), gyro_model("fog"), name="ja5v+fog")


def test_strategy_and_factory():
    assert "smoother" in [s.value for s in Strategy]
    assert NavConfig().strategy == "smoother"  # the default, everywhere
    assert isinstance(make_navigator(NavConfig(strategy="smoother")).strategy, FilterSmoother)
    assert not isinstance(
        make_navigator(NavConfig(strategy="stop-and-go")).strategy, FilterSmoother
    )


def test_zaru_estimates_a_constant_gyro_bias_within_its_sigma():
    # constant biases only (no wander), so the truth at the end is the turn-on bias
    gyro = gyro_model("fog").without("bias_gm", "bias_rw", "scale_factor", "misalignment")
    accel = accel_model("ja5v").without("bias_gm", "bias_rw")
    sim = simulate(interval=10.0, seed=4, gyro=gyro, accel=accel)
    r = run_survey(sim.samples, sim.marks, smoother_cfg(sim), sim.earth)
    nav = r.navigator
    err = nav.bias[BG] - gyro.bias
    sigma = np.sqrt(np.diag(nav.strategy.P)[DBG])
    assert np.all(np.abs(err) < 3 * sigma), (err, sigma)
    # and the stays taught it more than the alignment alone (1/sqrt(10 s) of noise)
    assert np.all(sigma < np.array(PAPER_IMU.gyro.noise_density) / np.sqrt(10.0))


@pytest.mark.parametrize("interval", [30.0, 50.0])
def test_smoothed_segments_beat_the_paper_zupt(interval):
    ours, paper = [], []
    for seed in (1, 2, 3):
        sim = simulate(interval=interval, seed=seed)
        ours.append(
            end_error(sim, run_survey(sim.samples, sim.marks, smoother_cfg(sim), sim.earth))[0]
        )
        paper.append(end_error(sim, run_survey(sim.samples, sim.marks, PAPER, sim.earth))[0])
    assert np.median(ours) < 0.5 * np.median(paper), (ours, paper)


def test_states_carry_sigma_and_paper_strategies_nan():
    sim = simulate(interval=20.0, seed=2)
    r = run_survey(sim.samples, sim.marks, smoother_cfg(sim), sim.earth)
    moving = r.states.moving
    assert np.all(np.isfinite(r.states.sigma_h[moving]))
    assert np.all(r.states.sigma_h[moving] > 0) and np.all(r.states.sigma_v[moving] > 0)
    # uncertainty grows while moving, the stays hold it
    seg = r.segments[1]
    assert seg.sigma_h is not None and seg.cov.shape == (len(seg.t), 3, 3)
    r0 = run_survey(sim.samples, sim.marks, PAPER, sim.earth)
    assert np.all(np.isnan(r0.states.sigma_h))


def test_batch_invariance():
    sim = simulate(interval=10.0, seed=5)
    samples = sim.samples[:20000]
    marks = [m for m in sim.marks if m[1] < samples[-1, 0]]
    cfg = smoother_cfg(sim, refine_marks=False)
    whole = run_survey(samples, marks, cfg, sim.earth)
    parts = run_survey(samples, marks, cfg, sim.earth, batch=777)
    assert np.array_equal(whole.states.pos, parts.states.pos)
    assert np.array_equal(whole.states.sigma_h, parts.states.sigma_h, equal_nan=True)
    assert np.array_equal(whole.corrected, parts.corrected)


def test_smoothing_beside_the_filter_gives_the_same_segments_and_raises_its_fault(monkeypatch):
    from ins.strategies import smoothing

    sim = simulate(interval=10.0, seed=5)
    t_stop = [t for kind, t in sim.marks if kind == "stop"][3]
    k = int(np.searchsorted(sim.samples[:, 0], t_stop + 0.5))
    known = [(t_stop + 0.5, sim.truth.r[k], 0.005)]  # a re-smoothing of several windows
    cfg = smoother_cfg(sim)
    started = []
    start = smoothing._Smoothing.start
    monkeypatch.setattr(
        smoothing._Smoothing, "start", lambda job: started.append(job) or start(job)
    )
    runs = {}
    for name, least in (("beside", 0), ("in turn", 10**12)):
        monkeypatch.setattr(smoothing, "BACKGROUND_MIN", least)
        runs[name] = run_survey(sim.samples, sim.marks, cfg, sim.earth, known_points=known)
    # compiled on more cores than one, the smoothing has a thread; as Python, it would not
    assert len(started) > 10 if smoothing.THREADS else not started
    a, b = (runs[n].segments for n in ("beside", "in turn"))
    assert [s.index for s in a] == [s.index for s in b] and len(a) > 10
    for x, y in zip(a, b, strict=True):
        assert x.pos.tobytes() == y.pos.tobytes() and x.t.tobytes() == y.t.tobytes()
        assert x.sigma_h.tobytes() == y.sigma_h.tobytes() and x.valid == y.valid
    assert runs["beside"].corrected.tobytes() == runs["in turn"].corrected.tobytes()

    def broken(*args):
        raise FloatingPointError("smoother diverged")

    monkeypatch.setattr(smoothing, "BACKGROUND_MIN", 0)
    monkeypatch.setattr(smoothing, "rts", broken)
    with pytest.raises(FloatingPointError, match="smoother diverged"):
        run_survey(sim.samples, sim.marks, cfg, sim.earth)  # on the caller's thread


def test_known_point_closes_the_traverse():
    sim = simulate(interval=20.0, seed=3)
    cfg = smoother_cfg(sim)
    free = run_survey(sim.samples, sim.marks, cfg, sim.earth)
    e_free, k = end_error(sim, free)
    t_stop = [t for kind, t in sim.marks if kind == "stop"][-1]
    # the end point is a control point: coordinates known to 5 mm
    known = [(t_stop + 0.5, sim.truth.r[k], 0.005)]
    closed = run_survey(sim.samples, sim.marks, cfg, sim.earth, known_points=known)
    e_closed, _ = end_error(sim, closed)
    assert e_closed < 0.02 < e_free

    # the smoother spread the closure back: the whole route improved, not just its
    # end (one sample in the middle may not: its error need not correlate with the end's)
    def rms(r):
        return np.sqrt(np.mean(np.sum((r.corrected - sim.truth.r)[:, :2] ** 2, axis=1)))

    assert rms(closed) < 0.5 * rms(free), (rms(closed), rms(free))


def test_a_known_point_given_after_the_last_epoch_at_rest_is_dropped_not_moved_on():
    sim = simulate(interval=20.0, seed=3)
    cfg = smoother_cfg(sim)
    free = run_survey(sim.samples, sim.marks, cfg, sim.earth)
    t_go = [t for kind, t in free.marks if kind == "go"][2]  # as refined to the data
    # 1 ms before a go: no whole epoch at rest is left, and the next stop is another
    # point, so this stop's coordinates (within the gate here) must not be applied there
    k = int(np.searchsorted(sim.samples[:, 0], t_go - 0.001))
    late = [(t_go - 0.001, sim.truth.r[k], 0.005)]
    r = run_survey(sim.samples, sim.marks, cfg, sim.earth, known_points=late)
    assert any("known point dropped" in p for p in r.problems)
    assert r.navigator.strategy.known_points_used == 0
    assert np.array_equal(r.corrected, free.corrected)


def test_history_kept_for_re_smoothing_is_bounded_and_changes_nothing_without_known_points():

    sim = simulate(interval=20.0, seed=3)
    cfg = smoother_cfg(sim)
    long_ = run_survey(sim.samples, sim.marks, cfg, sim.earth)
    short = run_survey(sim.samples, sim.marks, cfg.replace(max_history=20.0), sim.earth)
    assert np.array_equal(long_.corrected, short.corrected)
    # 20 s of 50 Hz epochs, plus one segment and stay, plus the quarter compaction slack
    kept = short.navigator.strategy.epochs.n
    assert kept < 4 / 3 * (20.0 + 25.0) * 50, kept
    assert long_.navigator.strategy.epochs.n > 2 * kept  # the survey is longer than 20 s


@pytest.mark.parametrize("term", ["scale", "crab"])
def test_the_along_track_scale_and_crab_of_the_accelerometers_are_estimated(term):
    """An error proportional to the body-x specific force: the paper's ZUPT keeps
    exactly s D (scale) or m R90 D (crab), D the displacement; the filter's body-x
    sensitivity states see it across the route's grades and turns."""
    import dataclasses

    from hal.sim.sensors import perfect

    sf, mis = np.zeros(3), np.zeros((3, 3))
    if term == "scale":
        sf[0] = 1e-3
    else:
        mis[1, 0] = 1e-3
    acc = dataclasses.replace(perfect(), scale_factor=sf, misalignment=mis)
    sim = simulate(interval=20.0, seed=1, gyro="perfect", accel=acc)
    k = None
    err = {}
    # the description says where the residual is (the simulator's own reports one bound
    # for every axis, and the filter would take the other columns' as dynamic noise)
    spec = imu_spec(sim.accel, sim.gyro)
    spec = spec.model_copy(
        update={
            "accel": spec.accel.model_copy(
                update={
                    "scale_factor": tuple(np.abs(sf)),
                    "misalignment": tuple(np.abs(mis).max(axis=1)),
                }
            )
        }
    )
    for strategy in ("stop-and-go", "smoother"):
        cfg = NavConfig(strategy=strategy, imu=spec)
        r = run_survey(sim.samples, sim.marks, cfg, sim.earth)
        k = r.end_index(sim.marks)
        err[strategy] = r.corrected[k] - sim.truth.r[k]
    d = sim.truth.r[k] - sim.truth.r[0]
    expect = 1e-3 * (d if term == "scale" else np.array([-d[1], d[0], 0.0]))
    assert np.linalg.norm(err["stop-and-go"][:2] - expect[:2]) < 0.1 * np.linalg.norm(expect[:2])
    assert np.linalg.norm(err["smoother"][:2]) < 0.2 * np.linalg.norm(expect[:2]), err
