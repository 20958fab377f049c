"""The insd command line: simulate, replay, bench (real subprocess for one)."""

import json
import subprocess
import sys

import numpy as np
import pytest

from daq.cli import main


def run_json(capsys, *argv):
    assert main(list(argv)) == 0
    return json.loads(capsys.readouterr().out)


def test_simulate_json_summary(capsys):
    out = run_json(capsys, "simulate", "--route", "paper", "--interval", "20", "--json")
    for key in ("eps_h", "eps_v", "max_h", "distance_m", "duration_s", "samples"):
        assert key in out
    assert 160 < out["distance_m"] < 168
    assert out["segments"] == 9  # 164 m in 20 m stops, the last one short
    assert out["eps_h"] < out["max_h"] + 1e-9


def test_simulate_out_then_replay_gives_the_same_survey(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    sim = run_json(capsys, "simulate", "--seed", "4", "--json", "--out", str(csv))
    pos = tmp_path / "pos.csv"
    rep = run_json(capsys, "replay", str(csv), "--json", "--out", str(pos))
    assert rep["eps_h"] == pytest.approx(sim["eps_h"], abs=1e-6)
    assert rep["segments"] == sim["segments"]
    header = pos.read_text().splitlines()[0].split(",")
    assert header[:10] == ["t", "x", "y", "z", "vx", "vy", "vz", "roll", "pitch", "yaw"]
    data = np.loadtxt(pos, delimiter=",", skiprows=1)
    assert data.shape[0] == rep["samples"]


def test_replay_strategy_switch_changes_the_result(tmp_path, capsys):
    csv = tmp_path / "run.csv"
    run_json(capsys, "simulate", "--json", "--out", str(csv))
    sg = run_json(capsys, "replay", str(csv), "--json")
    ns = run_json(capsys, "replay", str(csv), "--json", "--strategy", "nonstop")
    assert ns["eps_h"] > 5 * sg["eps_h"]


@pytest.mark.parametrize(
    "content, message",
    [
        ("", "empty file"),
        ("t,ax,ay,az,gx,gy\n", "missing column(s) gz"),
        ("t,ax,ay,az,gx,gy,gz\n0,1,2,x,4,5,6\n", "line 2: column 'az': 'x' is not a number"),
        ("t,ax,ay,az,gx,gy,gz,mark\n0,0,0,9.8,0,0,0,halt\n", "'halt' is not 'stop' or 'go'"),
        ("t,ax,ay,az,gx,gy,gz,mark\n0,0,0,9.8,0,0,0,stop\n", "stop without a go"),
    ],
)
def test_replay_bad_csv_is_a_clear_error(tmp_path, capsys, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    assert main(["replay", str(path)]) == 2
    assert message in capsys.readouterr().err


def test_replay_flags_nan_samples_without_crashing(tmp_path, capsys):
    lines = ["t,ax,ay,az,gx,gy,gz,mark"]
    for i in range(2000):
        mark = "go" if i == 1000 else ""
        ax = "nan" if i == 1500 else "0"
        lines.append(f"{i / 500},{ax},0,9.8,0,0,0,{mark}")
    path = tmp_path / "nan.csv"
    path.write_text("\n".join(lines) + "\n")
    out = run_json(capsys, "replay", str(path), "--json")
    assert out["rejected"] == 1
    assert all(np.isfinite(out["end_estimate"]))


def test_console_script_runs_as_a_real_process():
    proc = subprocess.run(
        [sys.executable, "-m", "daq.cli", "simulate", "--interval", "30", "--json"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    assert json.loads(proc.stdout)["samples"] > 50_000
