"""``insd replay --json``: one shape whether the source is a table or a recording: one
JSON object on one line (a line a survey of a directory), each with the same core keys
(docs/outputs.md)."""

from __future__ import annotations

import gzip
import json
import shutil
from pathlib import Path

import pytest

from daq.cli import main

DATA = Path(__file__).parent / "data" / "recording-0.1"
CORE = {"samples": int, "segments": int, "end_estimate": list, "problems": list}


def recording(at: Path) -> Path:
    at.mkdir(parents=True)
    for name in ("config.json", "meta.json"):
        shutil.copy(DATA / name, at / name)
    with gzip.open(DATA / "stream.rec.gz", "rb") as f:
        (at / "stream.rec").write_bytes(f.read())
    return at


def lines(capsys, *argv) -> list[dict]:
    assert main(list(argv)) == 0
    out = capsys.readouterr().out
    assert out.endswith("\n")
    return [json.loads(x) for x in out.splitlines()]


def core(summary: dict) -> None:
    for key, kind in CORE.items():
        assert isinstance(summary[key], kind), (key, summary[key])
    assert len(summary["end_estimate"]) == 3
    assert all(isinstance(v, float) for v in summary["end_estimate"])
    assert summary["samples"] > 0


@pytest.fixture(scope="module")
def table(tmp_path_factory):
    path = tmp_path_factory.mktemp("table") / "run.csv"
    assert main(["simulate", "--interval", "50", "--out", str(path)]) == 0
    return path


def test_a_table_and_a_recording_print_one_line_of_the_same_core(tmp_path, capsys, table):
    (t,) = lines(capsys, "replay", str(table), "--json")
    (r,) = lines(capsys, "replay", str(recording(tmp_path / "survey")), "--json")
    core(t)
    core(r)
    assert r["recording"].endswith("survey") and "recording" not in t
    # the recording's end estimate is its last segment's corrected end (its closure)
    assert r["end_estimate"] == r["closure_m"] and r["segments"] > 0


def test_a_directory_of_surveys_prints_a_line_each(tmp_path, capsys):
    for name in ("a", "b"):
        recording(tmp_path / "day" / name)
    got = lines(capsys, "replay", str(tmp_path / "day"), "--json")
    assert [Path(r["recording"]).name for r in got] == ["a", "b"]
    for r in got:
        core(r)
    assert got[0]["samples"] == got[1]["samples"]
