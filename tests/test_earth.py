"""The Earth model of the fixed frame: rate, normal gravity and its field."""

import math

import numpy as np

from ins.earth import OMEGA_E, Earth, normal_gravity


def test_normal_gravity_known_values():
    assert math.isclose(normal_gravity(0.0), 9.7803253359, rel_tol=1e-12)
    assert math.isclose(normal_gravity(math.pi / 2), 9.8321849378, rel_tol=1e-9)
    # free-air gradient about -3.086e-6 /s^2
    dg = normal_gravity(0.7, 100.0) - normal_gravity(0.7, 0.0)
    assert math.isclose(dg / 100.0, -3.086e-6, rel_tol=0.01)


def test_earth_rate_points_north_and_up():
    e = Earth(latitude=math.radians(35.7))
    assert math.isclose(np.linalg.norm(e.omega), OMEGA_E, rel_tol=1e-12)
    assert e.omega[1] == 0.0
    assert math.isclose(e.omega[2] / OMEGA_E, math.sin(math.radians(35.7)), rel_tol=1e-12)


def test_declination_turns_earth_rate_toward_west():
    # magnetic north 7 deg east of true north: true north lies 7 deg toward +Y (west)
    e = Earth(latitude=0.6, declination=math.radians(7.0))
    assert math.isclose(math.degrees(math.atan2(e.omega[1], e.omega[0])), 7.0, rel_tol=1e-9)


def test_gravity_tilts_by_distance_over_radius():
    e = Earth(latitude=0.6)
    for r in ([1000.0, 0, 0], [0, 1000.0, 0]):
        g = e.gravity(np.array(r))
        tilt = math.atan2(math.hypot(g[0], g[1]), -g[2])
        assert math.isclose(tilt, 1000.0 / 6.37e6, rel_tol=0.01)
        # it tilts back toward the origin's vertical axis
        assert np.dot(g[:2], r[:2]) < 0
    g_up = e.gravity(np.array([0, 0, 10.0]))
    assert math.isclose(-g_up[2], normal_gravity(0.6, 10.0), rel_tol=1e-9)
