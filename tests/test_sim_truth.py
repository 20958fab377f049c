"""Truth consistency: the ideal sensor signals, integrated by an independent
reference strap-down integrator, give back the true trajectory; at rest the
sensors read exactly the Earth rate and minus gravity in body axes."""

import math

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.profile import Profile
from hal.sim.route import load_route
from hal.sim.truth import compute_truth
from ins.earth import Earth


def _deriv(C, v, r, w, f, om, g0, G):
    """dC/dt = C[w×] - [ω×]C,  dv/dt = C f - 2 ω×v + g(r),  dr/dt = v, in plain floats
    (C a tuple of 9, row-major; vectors tuples of 3): an integrator independent of
    the project's own."""
    c00, c01, c02, c10, c11, c12, c20, c21, c22 = C
    rows = ((c00, c01, c02), (c10, c11, c12), (c20, c21, c22))
    dC = []
    for ci in rows:
        dC += [
            ci[1] * w[2] - ci[2] * w[1],
            ci[2] * w[0] - ci[0] * w[2],
            ci[0] * w[1] - ci[1] * w[0],
        ]
    for j in range(3):
        c0, c1, c2 = rows[0][j], rows[1][j], rows[2][j]
        dC[j] -= om[1] * c2 - om[2] * c1
        dC[3 + j] -= om[2] * c0 - om[0] * c2
        dC[6 + j] -= om[0] * c1 - om[1] * c0
    cor = (om[1] * v[2] - om[2] * v[1], om[2] * v[0] - om[0] * v[2], om[0] * v[1] - om[1] * v[0])
    dv = tuple(
        ci[0] * f[0]
        + ci[1] * f[1]
        + ci[2] * f[2]
        - 2.0 * cor[i]
        + g0[i]
        + G[i][0] * r[0]
        + G[i][1] * r[1]
        + G[i][2] * r[2]
        for i, ci in enumerate(rows)
    )
    return dC, dv, v


def _step(x, h, d):
    return tuple(a + h * b for a, b in zip(x, d, strict=True))


def rk4_strapdown(t, w, f, C0, v0, r0, om, g0, G):
    """Classical RK4 with step t[k+2]-t[k], using sample k+1 as the midpoint.
    Returns C, v, r at every other sample."""
    n = (len(t) - 1) // 2
    w, f, t = w.tolist(), f.tolist(), t.tolist()
    om, g0, G = tuple(om), tuple(g0), np.asarray(G).tolist()
    C, v, r = tuple(np.ravel(C0)), tuple(v0), tuple(r0)
    Cs, vs, rs = [C], [v], [r]
    for i in range(n):
        k = 2 * i
        h = t[k + 2] - t[k]
        a1, b1, c1 = _deriv(C, v, r, w[k], f[k], om, g0, G)
        a2, b2, c2 = _deriv(
            _step(C, h / 2, a1),
            _step(v, h / 2, b1),
            _step(r, h / 2, c1),
            w[k + 1],
            f[k + 1],
            om,
            g0,
            G,
        )
        a3, b3, c3 = _deriv(
            _step(C, h / 2, a2),
            _step(v, h / 2, b2),
            _step(r, h / 2, c2),
            w[k + 1],
            f[k + 1],
            om,
            g0,
            G,
        )
        a4, b4, c4 = _deriv(
            _step(C, h, a3), _step(v, h, b3), _step(r, h, c3), w[k + 2], f[k + 2], om, g0, G
        )
        C = tuple(
            x + h / 6 * (p + 2 * q + 2 * s + u)
            for x, p, q, s, u in zip(C, a1, a2, a3, a4, strict=True)
        )
        v = tuple(
            x + h / 6 * (p + 2 * q + 2 * s + u)
            for x, p, q, s, u in zip(v, b1, b2, b3, b4, strict=True)
        )
        r = tuple(
            x + h / 6 * (p + 2 * q + 2 * s + u)
            for x, p, q, s, u in zip(r, c1, c2, c3, c4, strict=True)
        )
        Cs.append(C)
        vs.append(v)
        rs.append(r)
    return np.array(Cs).reshape(-1, 3, 3), np.array(vs), np.array(rs)


def _integrate(truth, earth):
    return rk4_strapdown(
        truth.t,
        truth.w_ib_b,
        truth.f_b,
        truth.C[0],
        truth.v[0],
        truth.r[0],
        earth.omega,
        np.array([0.0, 0.0, -earth.gamma0]),
        earth.gradient,
    )


@pytest.mark.parametrize("interval", [None, 10.0])
def test_ideal_signals_integrate_back_to_truth(interval):
    """Whole paper route at 1.4 m/s, truth at 1 kHz, RK4 at 500 Hz: the truth's
    signals and trajectory agree to far better than 1 mm (measured ~1e-9 m)."""
    route, earth = load_route("paper"), Earth()
    prof = Profile(route.length, speed=1.4, interval=interval)
    t = np.arange(int(prof.duration * 1000) // 2 * 2 + 1) / 1000.0
    truth = compute_truth(route, prof, earth, t)
    C, v, r = _integrate(truth, earth)
    pos_err = np.linalg.norm(r - truth.r[::2], axis=1).max()
    assert pos_err < 1e-6  # m; the brief asks for 1 mm
    assert np.abs(v - truth.v[::2]).max() < 1e-8
    assert np.abs(C - truth.C[::2]).max() < 1e-10
    # and the route's inclined length was travelled
    assert truth.s[-1] == pytest.approx(route.length, abs=1e-9)


def test_the_earth_rate_and_coriolis_matter():
    """Without the Earth-rate and Coriolis terms the same integration drifts by
    far more than 1 mm: the test above could fail."""
    route, earth = load_route("paper"), Earth()
    prof = Profile(route.length, speed=1.4, interval=None)
    t = np.arange(int(prof.duration * 1000) // 2 * 2 + 1) / 1000.0
    truth = compute_truth(route, prof, earth, t)
    _, _, r = rk4_strapdown(
        truth.t,
        truth.w_ib_b,
        truth.f_b,
        truth.C[0],
        truth.v[0],
        truth.r[0],
        np.zeros(3),
        np.array([0.0, 0.0, -earth.gamma0]),
        earth.gradient,
    )
    assert np.linalg.norm(r[-1] - truth.r[-1]) > 0.05


def test_at_rest_sensors_read_earth_rate_and_minus_gravity():
    run = simulate(gyro="perfect", accel="perfect", vibration=False, interval=None)
    tr, e = run.truth, run.earth
    rest = tr.t < run.marks[0][1]
    assert rest.sum() > 4000
    C0 = tr.C[0]
    np.testing.assert_array_equal(run.samples[rest, 4:], tr.w_ib_b[rest])
    np.testing.assert_allclose(
        tr.w_ib_b[rest], np.tile(C0.T @ e.omega, (rest.sum(), 1)), rtol=0, atol=1e-20
    )
    minus_g_body = -C0.T @ e.gravity(np.zeros(3))
    np.testing.assert_allclose(tr.f_b[rest], np.tile(minus_g_body, (rest.sum(), 1)), atol=1e-14)
    assert np.linalg.norm(tr.w_ib_b[0]) == pytest.approx(7.292115e-5, rel=1e-12)
    assert np.linalg.norm(tr.f_b[0]) == pytest.approx(e.gamma0, rel=1e-12)
    # the paper route starts on its first grade: pitch from the grade, yaw north
    roll, pitch, yaw = run.euler0
    assert roll == 0.0 and yaw == 0.0 and pitch > 0.0
    assert math.atan2(tr.f_b[0, 0], tr.f_b[0, 2]) == pytest.approx(pitch, abs=1e-4)


def test_velocity_follows_the_route():
    run = simulate(gyro="perfect", accel="perfect", vibration=False, interval=20.0)
    tr = run.truth
    np.testing.assert_allclose(np.linalg.norm(tr.v, axis=1), tr.speed, atol=1e-12)
    assert not tr.moving[tr.speed == 0].any()
    np.testing.assert_allclose(tr.r[-1], run.route.evaluate([run.route.length]).r[0], atol=1e-12)
