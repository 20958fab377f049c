"""Control points surveyed on the map: latitude, longitude and height, placed in the
survey's frame by its origin; the start point itself named by a known point."""

from __future__ import annotations

import numpy as np
import pytest

from daq.cli import main
from daq.config import ConfigError, load_config, localize_points, place_origin
from daq.outputs.geodesy import Origin, local_to_geodetic
from ins.knownpoints import parse_known_points
from tests.test_cli import run_json, with_point_column

ORIGIN = Origin(latitude=35.7, longitude=139.7, height=40.0, declination=-7.5)


def test_a_geodetic_point_is_placed_by_the_origin_and_maps_back():
    table = parse_known_points(
        {
            "points": {
                "GCP": {
                    "latitude": 35.70012,
                    "longitude": 139.70031,
                    "height": 41.2,
                    "sigma": 0.01,
                },
                "BM": {"north": 1.0, "west": 2.0, "up": 3.0},
            }
        }
    )
    assert not table["GCP"].placed and table["BM"].placed
    placed = localize_points(table, ORIGIN)
    lat, lon, h = local_to_geodetic(placed["GCP"].r, ORIGIN)
    assert lat[0] == pytest.approx(35.70012, abs=1e-11)
    assert lon[0] == pytest.approx(139.70031, abs=1e-11)
    assert h[0] == pytest.approx(41.2, abs=1e-6)
    # 13.3 m north and 28.1 m east of the origin; magnetic north 7.5 deg west of true:
    # X = E sin D + N cos D = 9.5 m, Y = -E cos D + N sin D = -29.6 m
    assert placed["GCP"].r[:2] == pytest.approx([9.54, -29.6], abs=0.05)
    assert np.array_equal(placed["BM"].r, [1.0, 2.0, 3.0])
    with pytest.raises(ConfigError, match="'GCP' is given by latitude and longitude"):
        localize_points(table, Origin(latitude=35.7))


@pytest.mark.parametrize(
    "point, says",
    [
        ({"latitude": 35.7, "longitude": 139.7, "height": 1, "north": 2}, "not both"),
        ({"latitude": 95.0, "longitude": 139.7, "height": 1}, "latitude must be in [-90, 90]"),
        ({"latitude": 35.7, "longitude": 139.7}, "needs numbers latitude, longitude, height"),
        ({"north": 1, "west": 2, "up": 3, "colour": "red"}, "unknown field colour"),
    ],
)
def test_a_bad_point_names_itself_and_the_field(point, says):
    with pytest.raises(ValueError, match="known point 'P'") as e:
        parse_known_points({"points": {"P": point}})
    assert says in str(e.value)


def _points(tmp_path):
    p = tmp_path / "points.toml"
    p.write_text(
        "[points.START]\nlatitude = 35.68\nlongitude = 139.76\nheight = 45.5\n"
        "[points.BM1]\nnorth = 1.0\nwest = 0.0\nup = 0.0\n"
    )
    return p


def test_the_start_point_named_by_a_known_point(tmp_path):
    pts = _points(tmp_path)
    cfg = tmp_path / "insd.toml"
    cfg.write_text(
        f'[navigation]\nknown_points = "{pts}"\n'
        '[navigation.origin]\npoint = "START"\ngrid = "EPSG:6677"\n'
    )
    c = load_config(cfg)
    o = c.navigation.origin
    assert (o.latitude, o.longitude, o.height, o.point) == (35.68, 139.76, 45.5, None)
    assert o.grid == "EPSG:6677" and c.nmea_active
    assert np.allclose(c.known_points_table()["START"].r, 0.0, atol=1e-9)
    for name, says in (("BM1", "given in the fixed frame"), ("NOPE", "no known point named")):
        cfg.write_text(
            f'[navigation]\nknown_points = "{pts}"\n[navigation.origin]\npoint = "{name}"\n'
        )
        with pytest.raises(ConfigError, match="navigation.origin.point") as e:
            load_config(cfg)
        assert says in str(e.value)
    with pytest.raises(ConfigError, match="origin.point"):
        place_origin(Origin(point="START"), {}, "origin.point")


def test_replay_closes_on_a_geodetic_end_point(tmp_path, capsys):
    """The simulated trailer's true end put on the map and given back as a geodetic
    control point: the smoother closes on it as on the same point in metres."""
    csv = tmp_path / "run.csv"
    sim = run_json(
        capsys, "simulate", "--seed", "2", "--interval", "30", "--json", "--out", str(csv)
    )
    data = np.genfromtxt(csv, delimiter=",", names=True, dtype=None, encoding=None)
    stop_t = data["t"][data["mark"] == "stop"][-1]
    with_point_column(csv, tmp_path / "kp.csv", "END", min(stop_t + 1.0, data["t"][-1]))
    lat, lon, h = local_to_geodetic(np.array(sim["end_true"]), ORIGIN)
    (tmp_path / "geo.toml").write_text(
        f"[points.END]\nlatitude = {float(lat[0])!r}\nlongitude = {float(lon[0])!r}\n"
        f"height = {float(h[0])!r}\n"
        "sigma = 0.003\n[points.START]\nlatitude = 35.7\nlongitude = 139.7\nheight = 40.0\n"
    )
    common = [
        "replay",
        str(tmp_path / "kp.csv"),
        "--json",
        "--strategy",
        "smoother",
        "--known-points",
        str(tmp_path / "geo.toml"),
        "--declination",
        "-7.5",
    ]
    fixed = run_json(capsys, *common, "--point", "START")
    assert fixed["eps_h"] < 0.02
    # without the origin on the map a geodetic point cannot be placed: a clear error
    assert main(common[:-2]) == 2
    assert "'END' is given by latitude and longitude" in capsys.readouterr().err
