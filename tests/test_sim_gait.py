"""The walking foot (hal.sim.gait): its ideal signals integrate back to its truth with
an independent integrator, it has the dynamics of a foot (4 g, 500 deg/s in the swing,
stances neither still nor turning-free), and it is what broke the filter on a real
foot: the paper's method gets through it, today's smoother does not."""

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.gait import FootProfile, Gait
from hal.sim.route import load_route
from ins.earth import Earth
from tests.test_sim_truth import _integrate


def test_the_foots_ideal_signals_integrate_back_to_its_truth():
    route, earth = load_route("walk"), Earth()
    prof = FootProfile(route.length, Gait(), align=1.0, final_stay=1.0)
    t = np.arange(int(prof.duration * 2000) // 2 * 2 + 1) / 2000.0  # truth at 2 kHz
    truth = prof.truth(route, earth, t)
    C, v, r = _integrate(truth, earth)  # RK4 at 1 kHz
    assert np.linalg.norm(r - truth.r[::2], axis=1).max() < 1e-5  # m over 40 m of swings
    assert np.abs(C - truth.C[::2]).max() < 1e-6
    # its velocity and rate are the derivatives of its position and attitude
    dt = 1e-4
    a, b = prof.truth(route, earth, t[1:-1:97] - dt), prof.truth(route, earth, t[1:-1:97] + dt)
    mid = prof.truth(route, earth, t[1:-1:97])
    np.testing.assert_allclose((b.r - a.r) / (2 * dt), mid.v, atol=1e-4)
    assert truth.r[-1] == pytest.approx(route.evaluate([prof.steps * prof.gait.stride]).r[0])


def test_a_foot_is_fast_in_its_swings_and_never_quite_still_at_its_stances():
    run = simulate(
        route="walk",
        motion="foot",
        gyro="perfect",
        accel="perfect",
        seed=1,
        align=1.0,
        final_stay=1.0,
    )
    tr = run.truth
    w = np.degrees(np.linalg.norm(tr.w_eb_b, axis=1))
    assert 450 < w.max() < 700 and np.linalg.norm(tr.a, axis=1).max() > 3.5 * 9.8
    marks = run.marks
    assert len(marks) == 2 * run.profile.steps and marks[0] == ("go", 1.0)
    stance = (~tr.moving) & (tr.t > 1.0) & (tr.t < tr.t[-1] - 1.0)
    v = np.linalg.norm(tr.v[stance], axis=1)
    assert 0.003 < v.max() < 0.03  # a sway of millimetres a second, not a standstill
    assert 10 < w[stance].max() < 40  # and a heel-to-toe rock: the rate is not the Earth's
    assert np.linalg.norm(tr.v[tr.t < 1.0], axis=1).max() == 0.0  # the first standstill is


def test_on_a_walking_foot_the_smoother_is_no_worse_than_the_papers_method():
    """The failure real data showed, reproduced and mended: on the mems foot (marks
    where it stands, the detector never agreeing) the default smoother ended 1.6 to
    2.1 m off with 73 to 86 m on the way; now, seed for seed, at most the paper's
    method's end error plus 5 cm, and never a metre off on the way."""
    from ins.config import NavConfig
    from ins.imupresets import preset_spec
    from ins.survey import run_survey

    out = {}
    for seed in (1, 2, 3):
        sim = simulate(route="walk", motion="foot", gyro="mems", accel="mems", seed=seed, align=1.0)
        for strategy in ("stop-and-go", "smoother"):
            cfg = NavConfig(
                strategy=strategy, imu=preset_spec("mems", "mems"), nhc=False, align_min=0.5
            )
            r = run_survey(sim.samples, list(sim.marks), cfg, sim.earth)
            d = np.linalg.norm((r.corrected - sim.truth.r)[:, :2], axis=1)
            out[seed, strategy] = (d[-1], d.max())
    for seed in (1, 2, 3):
        (paper, _), (smoother, worst) = out[seed, "stop-and-go"], out[seed, "smoother"]
        assert smoother <= paper + 0.05 and worst < 1.0, out
