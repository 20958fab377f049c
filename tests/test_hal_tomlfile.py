"""One reader of TOML files, one wording: the file's path, then why (hal.tomlfile); the
config, a calibration, an IMU file and a route all say it so."""

from __future__ import annotations

import os

import pytest

from daq.config import ConfigError, load_config
from hal.calibration import Calibration
from hal.imufile import load_spec
from hal.sim.route import RouteError, load_route
from hal.tomlfile import TomlFileError, read_toml


def test_a_table_is_read(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text('x = 1\n[t]\ny = "z"\n')
    assert read_toml(p) == {"x": 1, "t": {"y": "z"}}


@pytest.mark.parametrize(
    "make, says",
    [
        (lambda p: None, "a.toml: no such file"),
        (lambda p: p.mkdir(), "a.toml: a directory, not a TOML file"),
        (
            lambda p: p.write_bytes("# caf\u00e9\n".encode("latin-1")),
            "a.toml: not UTF-8 (byte 5); TOML files are UTF-8",
        ),
        (
            lambda p: p.write_text("x = 1\ny = = 2\n"),
            "a.toml: line 2, column 5: not valid TOML: Invalid value",
        ),
        (lambda p: p.write_text("x = [\n"), "a.toml: at the end: not valid TOML: Invalid value"),
        (
            lambda p: p.write_text("x = 1\nx = 2\n"),
            "a.toml: line 2, column 6: not valid TOML: Cannot overwrite a value",
        ),
    ],
)
def test_what_stops_a_file_is_said_after_its_path(tmp_path, make, says):
    p = tmp_path / "a.toml"
    make(p)
    with pytest.raises(TomlFileError) as e:
        read_toml(p)
    assert str(e.value) == f"{tmp_path}/{says}"
    assert isinstance(e.value, ValueError)


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_an_unreadable_file_says_permission_denied(tmp_path):
    p = tmp_path / "a.toml"
    p.write_text("x = 1\n")
    p.chmod(0)
    with pytest.raises(TomlFileError, match="a.toml: Permission denied"):
        read_toml(p)


def test_every_reader_says_it_alike(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[imu\n")
    want = f"{bad}: line 1, column 5: not valid TOML: Expected ']' at the end of a table"
    for read, error in (
        (load_config, ConfigError),
        (Calibration.load, TomlFileError),
        (load_spec, ValueError),
        (load_route, RouteError),
    ):
        with pytest.raises(error) as e:
            read(str(bad))
        assert str(e.value).startswith(want), (read, str(e.value))
    for read, what in ((load_spec, "IMU file"), (load_route, "route file")):
        with pytest.raises(ValueError, match=f"nope.toml: no such {what}$"):
            read(str(tmp_path / "nope.toml"))
