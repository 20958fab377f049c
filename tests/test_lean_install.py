"""The lean install (``pip install insd``, no extras): the daemon on the fake board
streams and serves the page, a CSV is read without pyarrow to the same survey, and what
needs an extra says which in one line, exit 2, no traceback.

The extras' libraries are refused by tests/lean/sitecustomize.py on PYTHONPATH (the
processes the daemon starts inherit it): the installed environment stands in for a
lean one without a minute of pip. The lean install's size: ``make lean``."""

from __future__ import annotations

import os
import subprocess
import sys
import tomllib

import httpx
import pytest

from daq.extras import EXTRA
from tests.test_daq_e2e import ROOT
from tests.test_web_daemon import FAKE, wait_for

LEAN = ROOT / "tests" / "lean"
LEAN_PATH = f"{LEAN}{os.pathsep}{ROOT}"
CORE = (
    "numpy",
    "serial",
    "can",
    "cantools",
    "zmq",
    "pydantic",
    "pymap3d",
    "pynmea2",
    "starlette",
    "uvicorn",
)


def insd(*argv, lean: bool = True, cwd=None) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=LEAN_PATH if lean else str(ROOT))
    return subprocess.run(
        [sys.executable, "-m", "daq.cli", *map(str, argv)],
        cwd=cwd or ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_the_lean_environment_refuses_every_extra_and_nothing_the_daemon_uses():
    code = (
        "import sys\nfor m in sys.argv[1:]:\n    try:\n        __import__(m)\n"
        "    except ModuleNotFoundError:\n        print(m)"
    )
    env = dict(os.environ, PYTHONPATH=LEAN_PATH)
    out = subprocess.run(
        [sys.executable, "-c", code, *sorted(EXTRA), *CORE],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    ).stdout
    assert out.split() == sorted(EXTRA)
    assert insd("--help").returncode == 0  # every command's module loads without them


def test_each_library_of_an_extra_is_installed_by_the_extra_its_message_names():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]

    def names(reqs):
        return {r.split(";")[0].split("[")[0].split(">")[0].split("=")[0].strip() for r in reqs}

    for lib, extra in EXTRA.items():
        assert lib in names(extras[extra]), (lib, extra)
        assert lib not in names(project["dependencies"])
    assert f"insd[{','.join(e for e in extras if e not in ('all', 'dev'))}]" in extras["all"]
    assert "insd[all]" in extras["dev"]


def test_the_lean_daemon_streams_serves_the_page_and_names_the_export_extra(daemon_factory):
    d = daemon_factory(
        FAKE + '[button]\nsource = "none"\n', wrap=["env", f"PYTHONPATH={LEAN_PATH}"]
    )
    d.pump(until=lambda t, m: t == "status" and m["device"] == "streaming")
    pos = d.pump(until=lambda t, m: t == "pos" and m["lat"] is not None)  # the fake origin
    assert pos["grid_easting"] is None
    st = wait_for(lambda: httpx.get(f"{d.web}/api/status").json())
    assert st["ok"] and st["device"] == "streaming"
    assert "<html" in httpx.get(f"{d.web}/").text.lower()
    (s,) = wait_for(lambda: httpx.get(f"{d.web}/api/surveys").json()["surveys"])
    url = f"{d.web}/api/surveys/{s['id']}/export"
    r = httpx.get(url, params={"format": "geojson"}, timeout=120.0)
    assert r.status_code == 422
    assert r.json()["error"] == (
        f"{s['id']}: GeoJSON needs the 'export' extra (geojson): pip install 'insd[export]'"
    )
    r = httpx.get(url, params={"format": "csv"}, timeout=120.0)  # no extra needed
    assert r.status_code == 200 and r.text.startswith("t,utc,northing,westing,elevation,lat")
    assert d.terminate() < 2.0 and d.proc.returncode == 0
    assert "Traceback" not in d.output()


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    """A simulated survey's CSV of samples, written by the full install."""
    path = tmp_path_factory.mktemp("lean") / "run.csv"
    p = insd(
        "simulate",
        "--strategy",
        "stop-and-go",
        "--speed",
        "1.5",
        "--interval",
        "50",
        "--out",
        path,
        lean=False,
    )
    assert p.returncode == 0, p.stderr
    return path


def test_a_csv_is_read_without_pyarrow_to_the_same_survey_and_trajectory(survey, tmp_path):
    full, lean = insd("replay", survey, "--json", lean=False), insd("replay", survey, "--json")
    assert lean.returncode == full.returncode == 0, lean.stderr
    assert lean.stdout == full.stdout
    for lean_ in (False, True):
        p = insd("replay", survey, "--out", tmp_path / f"pos-{lean_}.csv", lean=lean_)
        assert p.returncode == 0, p.stderr
    assert (tmp_path / "pos-True.csv").read_bytes() == (tmp_path / "pos-False.csv").read_bytes()


def _extra(extra: str, lib: str) -> str:
    return f"needs the '{extra}' extra ({lib}): pip install 'insd[{extra}]'"


ON_MAP = ("--latitude", "35", "--longitude", "139")
GRID = (*ON_MAP, "--grid", "EPSG:32654")


@pytest.mark.parametrize(
    "argv, message",
    [
        (
            ("export", "SURVEY", "--format", "geojson", "--out", "x.geojson"),
            "insd export: --format geojson " + _extra("export", "geojson"),
        ),
        (
            ("export", "SURVEY", *ON_MAP, "--out", "x.gpx"),
            "insd export: --format gpx " + _extra("export", "gpxpy"),
        ),
        (
            ("export", "SURVEY", *ON_MAP, "--out", "x.kml"),
            "insd export: --format kml " + _extra("export", "simplekml"),
        ),
        (
            ("export", "SURVEY", "--out", "x.parquet"),
            "insd export: --format parquet " + _extra("tables", "pyarrow"),
        ),
        (
            ("replay", "SURVEY", "--out", "x.parquet"),
            "insd replay: --out x.parquet " + _extra("tables", "pyarrow"),
        ),
        (
            ("replay", "x.arrow"),
            "insd replay: reading x.arrow (Arrow IPC) " + _extra("tables", "pyarrow"),
        ),
        (
            ("simulate", "--out", "x.csv"),
            "insd simulate: --out x.csv " + _extra("tables", "pyarrow"),
        ),
        (
            ("report", "SURVEY", "--out", "x"),
            "insd report: a report " + _extra("study", "matplotlib"),
        ),
        (
            ("experiment", "paper", "--out", "x"),
            "insd experiment: drawing the figures "
            + _extra("study", "matplotlib")
            + ", or --no-figures",
        ),
        (
            ("calibrate", "noise", "SURVEY", "--plot", "x.png"),
            "insd calibrate: --plot " + _extra("noise", "matplotlib"),
        ),
        (
            ("replay", "SURVEY", *GRID),
            "insd replay: error: --grid: a projected grid " + _extra("grid", "pyproj"),
        ),
        (
            ("run", "--check", *GRID),
            "insd: invalid configuration (the embedded default config):\n"
            "  navigation.origin.grid: a projected grid " + _extra("grid", "pyproj"),
        ),
        (
            ("run", "--check", "--config", "grid.toml"),
            "insd: invalid configuration (grid.toml):\n"
            "  navigation.origin.grid: a projected grid " + _extra("grid", "pyproj"),
        ),
    ],
)
def test_what_needs_an_extra_names_it_at_once_in_one_line(argv, message, survey, tmp_path):
    (tmp_path / "x.arrow").write_bytes(b"ARROW1")
    (tmp_path / "grid.toml").write_text(
        '[navigation.origin]\nlatitude = 35.0\nlongitude = 139.0\ngrid = "EPSG:32654"\n'
    )
    p = insd(*(survey if a == "SURVEY" else a for a in argv), cwd=tmp_path)
    assert (p.returncode, p.stderr.rstrip("\n")) == (2, message)
    assert sorted(f.name for f in tmp_path.iterdir()) == ["grid.toml", "x.arrow"]  # nothing made
