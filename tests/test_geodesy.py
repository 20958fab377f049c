"""daq.outputs.geodesy: the fixed frame (X magnetic north, Y west, Z up) on the Earth, checked
against facts that do not come from the code under test: the ellipsoid's radii of
curvature, a rotation's geometry, pymap3d's inverse, pyproj built independently, a grid
whose origin and scale are published."""

import math

import numpy as np
import pymap3d
import pytest
from pydantic import ValidationError
from pyproj import Transformer

from daq.outputs.geodesy import (
    Origin,
    enu_to_local,
    geodetic_to_local,
    grid_name,
    local_to_enu,
    local_to_geodetic,
    local_to_grid,
    plan_axes,
)
from ins.earth import radii

TOKYO = dict(latitude=35.7, longitude=139.7, height=40.0)


def test_one_metre_north_is_one_over_the_meridian_radius():
    o = Origin(**TOKYO)
    lat, lon, h = local_to_geodetic([1.0, 0.0, 0.0], o)
    m, _ = radii(math.radians(35.7))
    assert lat[0] - 35.7 == pytest.approx(math.degrees(1.0 / (m + 40.0)), rel=1e-6)
    assert lat[0] - 35.7 == pytest.approx(9.0e-6, abs=0.05e-6)  # the rule of thumb
    assert lon[0] == pytest.approx(139.7, abs=1e-12)


def test_one_metre_west_is_one_over_the_parallel_radius():
    o = Origin(**TOKYO)
    lat, lon, _ = local_to_geodetic([0.0, -1.0, 0.0], o)  # Y west: -1 is a metre east
    _, n = radii(math.radians(35.7))
    dlon = math.degrees(1.0 / ((n + 40.0) * math.cos(math.radians(35.7))))
    assert lon[0] - 139.7 == pytest.approx(dlon, rel=1e-6)
    assert lon[0] - 139.7 == pytest.approx(1.1e-5, abs=0.02e-5)
    assert lat[0] == pytest.approx(35.7, abs=1e-10)


def test_the_tangent_plane_falls_away_from_the_ellipsoid():
    # 100 m along the plane, the ellipsoid has dropped d^2 / 2R below it
    o = Origin(**TOKYO)
    _, _, h = local_to_geodetic([100.0, 0.0, 0.0], o)
    m, _ = radii(math.radians(35.7))
    assert h[0] - 40.0 == pytest.approx(100.0**2 / (2 * m), rel=1e-3)
    _, _, h = local_to_geodetic([0.0, 0.0, 2.5], o)
    assert h[0] == pytest.approx(42.5, abs=1e-9)


@pytest.mark.parametrize(
    "declination, xyz, east, north",
    [
        (0.0, (1, 0, 0), 0.0, 1.0),  # X is magnetic north
        (0.0, (0, 1, 0), -1.0, 0.0),  # Y is west
        (90.0, (1, 0, 0), 1.0, 0.0),  # magnetic north 90 deg east of true: east
        (90.0, (0, 1, 0), 0.0, 1.0),  # and magnetic west is then true north
        (-90.0, (1, 0, 0), -1.0, 0.0),
        (180.0, (1, 0, 0), 0.0, -1.0),
    ],
)
def test_declination_turns_magnetic_into_true_axes(declination, xyz, east, north):
    enu = local_to_enu(xyz, declination)
    np.testing.assert_allclose(enu[0], [east, north, xyz[2]], rtol=0, atol=1e-15)


def test_an_east_declination_puts_magnetic_north_east_of_the_meridian():
    # Tokyo's declination is about 7.5 deg west: walking magnetic north drifts west
    for d, sign in [(7.5, +1), (-7.5, -1)]:
        o = Origin(**TOKYO, declination=d)
        lat, lon, _ = local_to_geodetic([100.0, 0.0, 0.0], o)
        assert np.sign(lon[0] - 139.7) == sign
        e, n, _ = local_to_enu([100.0, 0.0, 0.0], d)[0]
        assert math.degrees(math.atan2(e, n)) == pytest.approx(d)  # bearing of X


def test_rotation_keeps_lengths_and_inverts():
    rng = np.random.default_rng(1)
    p = rng.normal(size=(50, 3)) * 100
    for d in (-13.0, 0.0, 7.5, 123.0):
        enu = local_to_enu(p, d)
        np.testing.assert_allclose(np.linalg.norm(enu, axis=1), np.linalg.norm(p, axis=1))
        np.testing.assert_allclose(enu_to_local(enu, d), p, rtol=0, atol=1e-12)
        e, n = plan_axes(p, d)
        np.testing.assert_array_equal(e, enu[:, 0])
        np.testing.assert_array_equal(n, enu[:, 1])


def test_round_trip_through_pymap3d_inverse():
    o = Origin(**TOKYO, declination=-7.4)
    rng = np.random.default_rng(2)
    p = rng.uniform(-500, 500, size=(200, 3))
    lat, lon, h = local_to_geodetic(p, o)
    assert lat.shape == lon.shape == h.shape == (200,)
    e, n, u = pymap3d.geodetic2enu(lat, lon, h, o.latitude, o.longitude, o.height)
    np.testing.assert_allclose(enu_to_local(np.column_stack([e, n, u]), -7.4), p, rtol=0, atol=1e-6)
    np.testing.assert_allclose(geodetic_to_local(lat, lon, h, o), p, rtol=0, atol=1e-6)


def test_nan_positions_stay_nan_and_do_not_spoil_the_others():
    o = Origin(**TOKYO)
    lat, lon, h = local_to_geodetic([[1.0, 0, 0], [np.nan, np.nan, np.nan]], o)
    assert np.isfinite(lat[0]) and np.isnan(lat[1]) and np.isnan(lon[1]) and np.isnan(h[1])


def test_longitude_wraps_across_the_antimeridian():
    o = Origin(latitude=0.0, longitude=179.9999, height=0.0)
    _, lon, _ = local_to_geodetic([0.0, -100.0, 0.0], o)  # 100 m east
    assert -180.0 <= lon[0] < -179.99


def test_utm_zone_agrees_with_pyproj_built_independently():
    o = Origin(**TOKYO, declination=-7.4, grid="EPSG:32654")
    p = np.array([[0.0, 0.0, 0.0], [120.0, -35.0, 2.0], [-80.0, 60.0, -1.0]])
    lat, lon, _ = local_to_geodetic(p, o)
    # EPSG:4326's own axis order is (lat, lon); EPSG:32654's is (easting, northing)
    t = Transformer.from_crs("EPSG:4326", "EPSG:32654")
    e_ref, n_ref = t.transform(lat, lon)
    e, n = local_to_grid(p, o)
    np.testing.assert_allclose(e, e_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(n, n_ref, rtol=0, atol=1e-6)
    assert 300_000 < e[0] < 500_000 and 3_900_000 < n[0] < 4_000_000  # west of 141E, 35.7N
    assert grid_name(o) == "WGS 84 / UTM zone 54N"


def test_japan_plane_zone_ix_origin_and_scale():
    # Zone IX's origin is 36N 139d50'E with scale 0.9999 on its central meridian
    o = Origin(latitude=36.0, longitude=139.0 + 50.0 / 60.0, height=0.0, grid="EPSG:6677")
    e, n = local_to_grid([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [0.0, -1000.0, 0.0]], o)
    assert abs(e[0]) < 1e-3 and abs(n[0]) < 1e-3
    assert n[1] == pytest.approx(999.9, abs=2e-3)  # along the meridian: k0 * 1000 m
    assert abs(e[1]) < 1e-3
    assert e[2] == pytest.approx(999.9, abs=2e-3)  # easting first, whatever the CRS order


def test_grid_needs_a_grid():
    with pytest.raises(ValueError, match="grid"):
        local_to_grid([0.0, 0.0, 0.0], Origin(**TOKYO))


def _error(**kw) -> tuple[tuple, str]:
    with pytest.raises(ValidationError) as e:
        Origin(**kw)
    err = e.value.errors()[0]
    return err["loc"], err["msg"]


@pytest.mark.parametrize(
    "kw, field",
    [
        (dict(TOKYO, latitude=90.5), "latitude"),
        (dict(TOKYO, latitude=-91), "latitude"),
        (dict(TOKYO, longitude=180.01), "longitude"),
        (dict(TOKYO, longitude=-200), "longitude"),
        (dict(TOKYO, latitude=float("nan")), "latitude"),
        (dict(TOKYO, declination=200), "declination"),
        (dict(TOKYO, lat=35.7), "lat"),
    ],
)
def test_bad_origins_name_the_field(kw, field):
    loc, _ = _error(**kw)
    assert loc == (field,)


@pytest.mark.parametrize(
    "grid, says",
    [
        ("EPSG:99999", "EPSG:99999 is not an EPSG code PROJ knows"),
        ("UTM54N", "not an EPSG code"),
        ("EPSG:4326", "not a projected grid"),
        ("EPSG:32655", "outside"),  # zone 55 (144E..150E) for a point at 139.7E
        ("EPSG:32754", "outside"),  # the southern hemisphere's zone 54
    ],
)
def test_bad_grids_name_the_field_and_say_why(grid, says):
    loc, msg = _error(**TOKYO, grid=grid)
    assert loc == ("grid",)
    assert says in msg


def test_a_grid_with_no_origin_is_an_error():
    with pytest.raises(ValidationError) as e:
        Origin(grid="EPSG:6677")
    msg = str(e.value)
    assert "needs the origin's latitude and longitude" in msg and "latitude, longitude" in msg


def test_origin_is_frozen_and_normalises_the_code():
    o = Origin(**TOKYO, grid="epsg:6677")
    assert o.grid == "EPSG:6677"
    with pytest.raises(ValidationError):
        o.latitude = 0.0


def test_ecef_to_geodetic_is_exact_against_pymap3d_s_inverse():
    """The closed form against pymap3d's geodetic2ecef of known points, poles, the
    antimeridian and heights from a mine to an aircraft."""
    import pymap3d

    from daq.outputs.geodesy import ecef_to_geodetic

    rng = np.random.default_rng(7)
    lat = np.r_[rng.uniform(-89.99, 89.99, 20000), 90.0, -90.0, 0.0, 35.7]
    lon = np.r_[rng.uniform(-179.999, 179.999, 20000), 0.0, 0.0, -179.9999999, 139.7]
    h = np.r_[rng.uniform(-2000.0, 12000.0, 20000), 10.0, -10.0, 0.0, 40.0]
    x, y, z = pymap3d.geodetic2ecef(lat, lon, h)
    la, lo, hh = ecef_to_geodetic(x, y, z)
    assert np.abs(la - lat).max() < 1e-12 and np.abs(hh - h).max() < 1e-7
    away = np.abs(lat) < 89.9  # a pole has every longitude
    assert np.abs((lo - lon + 180) % 360 - 180)[away].max() < 1e-12
    la2, lo2, h2 = pymap3d.ecef2geodetic(x, y, z)
    assert np.abs(la - la2).max() < 1e-12 and np.abs(hh - h2).max() < 1e-7
    nan = ecef_to_geodetic([np.nan], [0.0], [0.0])
    assert all(np.isnan(v[0]) for v in nan)


@pytest.mark.parametrize(
    "origin",
    [
        dict(TOKYO),
        dict(latitude=-33.9, longitude=-70.6, height=600.0, declination=-3.2),
        dict(latitude=89.9, longitude=179.99, height=0.0, declination=12.0),
    ],
)
def test_a_point_has_the_bits_it_has_in_an_array_and_those_of_pymap3d_s_plane(origin):
    """The daemon publishes point by point (GeodeticFrame.point), exports take arrays:
    the same bits, and the bits of pymap3d's enu2ecef followed by the closed form."""
    from daq.outputs.geodesy import ecef_to_geodetic, geodetic_frame

    o = Origin(**origin)
    rng = np.random.default_rng(3)
    xyz = rng.normal(0.0, 1.0, (3000, 3)) * 10.0 ** rng.uniform(-3, 4.5, (3000, 1))
    xyz[7] = np.nan
    enu = local_to_enu(xyz, o.declination)
    want = ecef_to_geodetic(
        *pymap3d.enu2ecef(
            enu[:, 0], enu[:, 1], enu[:, 2], o.latitude, o.longitude, o.height, deg=True
        )
    )
    frame = geodetic_frame(o)
    points = np.array([frame.point(*r) for r in xyz.tolist()]).T
    for w, a, p in zip(want, local_to_geodetic(xyz, o), points, strict=True):
        assert np.array_equal(a, w, equal_nan=True)
        assert np.array_equal(p, w, equal_nan=True)
    assert all(isinstance(v, float) for v in frame.point(1.0, 2.0, 3.0))
