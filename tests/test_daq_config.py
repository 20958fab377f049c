"""The daemon's config: defaults that run, errors that name the field, no unknown keys."""

from __future__ import annotations

import pytest

from daq.config import ConfigError, DaemonConfig, load_config, parse_config


def test_the_embedded_default_is_the_fake_board_with_the_smoother():
    cfg = DaemonConfig()
    assert cfg.source.kind == "fake" and cfg.source.pace == "realtime"
    assert cfg.navigation.strategy == "smoother"
    # the board's memory: 60 s of filter history kept for known points, and it reaches
    # the navigator
    assert cfg.navigation.nav_config().max_history == 60.0
    assert cfg.stream.endpoints == ["tcp://127.0.0.1:5557"] and cfg.stream.pos_rate_hz == 50
    assert cfg.calibration_config().accel.sensitivity == [5.0, 5.0, 5.0]


@pytest.mark.parametrize(
    "data,field,reason",
    [
        ({"stream": {"pos_rate_hz": 600}}, "stream.pos_rate_hz", "less than or equal to 500"),
        ({"stream": {"pos_rte_hz": 50}}, "stream.pos_rte_hz", "unknown key"),
        ({"navigaton": {}}, "navigaton", "unknown key"),
        ({"source": {"kind": "serial"}}, "source.port", "required"),
        ({"source": {"kind": "fake", "speed": 0}}, "source.speed", "greater than 0"),
        ({"source": {"kind": "serial", "port": "/dev/x", "baud": 115200}}, "source.baud", "230400"),
        ({"control": {"endpoint": "tcp://0.0.0.0:5558"}}, "control.endpoint", "localhost"),
        ({"navigation": {"strategy": "zupt"}}, "navigation.strategy", "stop-and-go"),
        ({"recording": {"fsync_interval": 5}}, "recording.fsync_interval", "1"),
        ({"button": {"mode": "tap"}}, "button.mode", "toggle"),
        (
            {"navigation": {"strategy": "stop-and-go", "known_points": "p.toml"}},
            "navigation.known_points",
            "'smoother'",
        ),
        ({"navigation": {"max_history": -1}}, "navigation.max_history", "greater than or equal"),
        ({"navigation": {"origin": {"latitude": 91}}}, "navigation.origin.latitude", "90"),
        (
            {"navigation": {"origin": {"latitude": 35, "longitude": 181}}},
            "navigation.origin.longitude",
            "180",
        ),
        (
            {"navigation": {"origin": {"latitude": 35, "longitude": 139, "grid": "EPSG:99999"}}},
            "navigation.origin.grid",
            "not an EPSG code PROJ knows",
        ),
        (
            {"navigation": {"origin": {"grid": "EPSG:6677"}}},
            "navigation.origin",
            "needs the origin's latitude and longitude",
        ),
        (
            {"source": {"kind": "serial", "port": "/dev/x"}, "nmea": {"enabled": True}},
            "nmea.enabled",
            "NMEA needs the start point on the Earth",
        ),
        ({"nmea": {"endpoint": "udp://x"}}, "nmea.endpoint", "'udp://x' is not tcp://HOST:PORT"),
        ({"nmea": {"rate_hz": 20}}, "nmea.rate_hz", "less than or equal to 10"),
    ],
)
def test_bad_config_names_the_field_and_the_reason(data, field, reason):
    with pytest.raises(ConfigError) as e:
        parse_config(data)
    line = next(ln for ln in str(e.value).splitlines() if ln.startswith(field + ":"))
    assert reason in line


def test_nmea_is_on_by_default_where_the_origin_is_on_the_map():
    assert parse_config({}).nmea_active  # the fake board's placeholder origin
    assert not parse_config({"source": {"kind": "serial", "port": "/dev/x"}}).nmea_active
    placed = {"navigation": {"origin": {"latitude": 35.0, "longitude": 139.0}}}
    assert parse_config({"source": {"kind": "serial", "port": "/dev/x"}, **placed}).nmea_active


@pytest.mark.parametrize(
    "data",
    [
        {},
        {"source": {"kind": "serial", "port": "/dev/x"}},
        {
            "source": {"kind": "serial", "port": "/dev/x"},
            "nmea": {"enabled": False},
            "navigation": {"origin": {"latitude": 35.0, "longitude": 139.0}},
        },
        {
            "source": {"kind": "serial", "port": "/dev/x"},
            "navigation": {"origin": {"latitude": 35.0, "longitude": 139.0}},
        },
    ],
)
def test_a_recordings_snapshot_validates_again_as_the_same_config(data):
    """What a recording keeps of the config is read back at replay: a serial board
    without an origin on the Earth (NMEA left off by default) must not read as NMEA asked
    for without one."""
    import json

    cfg = parse_config(data)
    again = DaemonConfig.model_validate(json.loads(json.dumps(cfg.snapshot())))
    assert again.nmea_active == cfg.nmea_active
    assert again.snapshot() == cfg.snapshot()


def test_shipped_configs_validate():
    from pathlib import Path

    files = [*Path("config").glob("insd*.toml"), *Path("config/examples").glob("*.toml")]
    assert files
    for f in files:
        cfg = load_config(f)
        cfg.known_points_table()
    assert load_config("config/examples/fake-smoother.toml").known_points_table()


def test_unreadable_files_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[stream\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_config(bad)


def test_known_points_load_relative_to_the_config_and_errors_name_the_field(tmp_path):
    (tmp_path / "points.toml").write_text("[points.BM1]\nnorth = 1.5\nwest = -2\nup = 0.25\n")
    cfg = tmp_path / "insd.toml"
    cfg.write_text('[navigation]\nstrategy = "smoother"\nknown_points = "points.toml"\n')
    table = load_config(cfg).known_points_table()
    assert list(table) == ["BM1"] and table["BM1"].r.tolist() == [1.5, -2.0, 0.25]
    assert table["BM1"].sigma == 0.005
    (tmp_path / "points.toml").write_text("[points.BM1]\nnorth = 1.5\nup = 0.25\n")
    with pytest.raises(ConfigError, match=r"navigation.known_points: .*'BM1'.*west"):
        load_config(cfg).known_points_table()
    (tmp_path / "points.toml").unlink()
    with pytest.raises(ConfigError, match="navigation.known_points: .*points.toml: no such file"):
        load_config(cfg).known_points_table()


def test_a_snapshot_that_recorded_nmea_on_without_an_origin_replays():
    """insd 0.2.0 recorded NMEA's default as asked for: a serial board without a
    longitude wrote nmea.enabled = true; read back it must be what the daemon did."""
    from daq.config import upgrade

    cfg = parse_config({"source": {"kind": "serial", "port": "/dev/x"}})
    old = cfg.model_dump(mode="json")
    old["nmea"]["enabled"] = True  # as that snapshot says
    with pytest.raises(ValueError, match="nmea.enabled"):
        DaemonConfig.model_validate(old)
    again = DaemonConfig.model_validate(upgrade(old))
    assert not again.nmea_active and again.nmea.enabled is False
