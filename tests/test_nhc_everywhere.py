"""--no-nhc and navigation.nhc = false reach the navigator on every command that
navigates: simulate, replay of a CSV, replay of a recording, run."""

import gzip
import json
import shutil
from pathlib import Path

from daq.cli import main
from daq.config import parse_config

DATA = Path(__file__).parent / "data" / "recording-0.1"


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_and_replay_of_a_csv_take_no_nhc(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    on = run_json(capsys, "simulate", "--interval", "50", "--json", "--out", str(csv))
    off = run_json(capsys, "simulate", "--interval", "50", "--json", "--no-nhc")
    assert on["eps_h"] != off["eps_h"]
    r_on = run_json(capsys, "replay", str(csv), "--json")
    r_off = run_json(capsys, "replay", str(csv), "--json", "--no-nhc")
    assert r_on["eps_h"] != r_off["eps_h"] and r_off["eps_h"] == off["eps_h"]


def test_replay_of_a_recording_takes_the_navigation_flags_and_says_so(tmp_path, capsys):
    rec = tmp_path / "survey"
    rec.mkdir()
    for name in ("config.json", "meta.json"):
        shutil.copy(DATA / name, rec / name)
    with gzip.open(DATA / "stream.rec.gz", "rb") as f:
        (rec / "stream.rec").write_bytes(f.read())
    live = run_json(capsys, "replay", str(rec), "--json")
    assert main(["replay", str(rec), "--json", "--no-nhc"]) == 0
    got = capsys.readouterr()
    assert "navigating with nhc over the recording's config" in got.err
    off = json.loads(got.out)
    assert live["end"] != off["end"]


def test_run_and_the_config_take_it():
    assert parse_config({"navigation": {"nhc": False}}).navigation.nav_config().nhc is False
    assert main(["run", "--no-nhc", "--check"]) == 0


def test_an_empty_directory_is_an_error(tmp_path, capsys):
    assert main(["replay", str(tmp_path)]) == 2
    assert f"insd replay: {tmp_path}: no recording (no stream.rec)" in capsys.readouterr().err
