"""The non-holonomic constraint of strategy "smoother" (``NavConfig.nhc``): its
measurement row, and its effect on a straight run."""

import dataclasses

import numpy as np
import pytest

from hal.sim import simulate
from hal.sim.route import Route
from hal.sim.sensors import perfect
from ins.attitude import dcm_from_euler
from ins.config import NavConfig
from ins.imu import DEG
from ins.imupresets import PAPER_IMU
from ins.measurements import nhc_row
from ins.state import DV, NX, PHI
from ins.survey import run_survey


def skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rot(phi):
    """exp([phi x])"""
    th = np.linalg.norm(phi)
    k = skew(phi / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def test_nhc_row_is_the_first_order_error_of_the_body_velocity():
    c = dcm_from_euler(0.05, -0.08, 2.3)
    v = c @ np.array([1.4, 0.0, 0.0])  # the truth: no lateral or vertical body velocity
    rng = np.random.default_rng(3)
    full, no_dv, no_phi = 0.0, 0.0, 0.0
    for _ in range(5):
        dv = rng.normal(0, 1e-3, 3)
        phi = rng.normal(0, 1e-3, 3)
        c_est = rot(phi) @ c  # C_est = (I + [phi x]) C to first order
        v_est = v + dv
        x = np.zeros(NX)
        x[DV], x[PHI] = dv, phi
        h = np.empty(NX)
        for j in (1, 2):
            z = nhc_row(c_est, v_est, j, h)
            assert z == pytest.approx((c_est.T @ v_est)[j], abs=1e-15)
            # first order: the residual is second order in the errors
            second = np.linalg.norm(phi) * (np.linalg.norm(phi) * 1.4 + np.linalg.norm(dv))
            assert abs(z - h @ x) < 2 * second, (j, z, h @ x)
            full += abs(z - h @ x)
            no_dv += abs(z - h[PHI] @ phi)
            no_phi += abs(z - h[DV] @ dv)
    # both parts matter: without either the residual is first order
    assert full < 0.05 * min(no_dv, no_phi), (full, no_dv, no_phi)


def straight_run(seed):
    """A 120 m straight segment, perfect accelerometers, a noisy roll gyro: the
    roll error's random walk tilts gravity into a lateral acceleration error."""
    route = Route.from_dict(
        {"name": "line", "waypoint": [{"x": 0, "y": 0, "z": 0}, {"x": 120, "y": 0, "z": 0}]}
    )
    dens = 0.05 * DEG
    gyro = dataclasses.replace(perfect("roll-noise"), noise_density=np.array([dens, 0.0, 0.0]))
    sim = simulate(route=route, interval=None, seed=seed, accel="perfect", gyro=gyro)
    # the filter knows the gyro noise; accelerometer terms stay the defaults (the
    # stationarity detector needs a nonzero noise level)
    gyro = PAPER_IMU.gyro.model_copy(
        update={
            "noise_density": (dens, 1e-6, 1e-6),
            "turn_on_bias": (1e-5,) * 3,
            "bias_instability": (1e-7,) * 3,
        }
    )
    imu = PAPER_IMU.model_copy(update={"gyro": gyro})
    lateral = {}
    for nhc in (False, True):
        cfg = NavConfig(strategy="smoother", imu=imu, nhc=nhc)
        r = run_survey(sim.samples, sim.marks, cfg, sim.earth)
        k = r.end_index(sim.marks)
        lateral[nhc] = (
            abs(r.states.pos[k, 1] - sim.truth.r[k, 1]),  # real-time (filter)
            abs(r.corrected[k, 1] - sim.truth.r[k, 1]),  # smoothed
        )
    return lateral


@pytest.mark.parametrize("seed", [1, 2])
def test_nhc_bounds_the_lateral_drift_of_a_long_straight_segment(seed):
    lat = straight_run(seed)
    for i in range(2):
        assert lat[True][i] < 0.05, lat
        assert lat[True][i] < 0.1 * lat[False][i], lat


def test_nhc_config():
    assert NavConfig().nhc  # on by default (see insd experiment smoother)
    with pytest.raises(ValueError):
        NavConfig(strategy="smoother", nhc_sigma=0.0)
