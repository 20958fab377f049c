"""insd adjust and simulate --known-ends: a traverse adjusted as a whole on its known
point, the stops' table, the closure report and its blunder test."""

import csv
import json
import math

import pytest

from daq.cli import main
from daq.post.simulation import stream_survey
from hal.sim import Scenario
from ins.config import NavConfig


def _figures(**kw):
    _, _, out = stream_survey(NavConfig(), Scenario(seed=1), **kw)
    return out


def test_the_closure_at_the_end_reaches_every_stop_of_the_traverse(tmp_path):
    plain_csv, adj_csv = tmp_path / "plain.csv", tmp_path / "adjusted.csv"
    _figures(out=str(plain_csv))
    out = _figures(known_ends=True, out=str(adj_csv))
    a = out["adjustment"]
    (c,) = a["closures"]
    # seed 1 ends 0.55 m off: the heading's drift, which no stop observes
    assert c["name"] == "END" and 0.3 < c["misclosure_h"] < 1.0
    assert c["test"] < c["bound"] and c["residual_h"] < 0.005
    assert a["stops"] == 17 and a["stops_max_h"] < 0.1
    # the stops' errors from the plain survey's corrected columns: far larger
    rows = list(csv.DictReader(open(plain_csv)))
    worst = max(
        math.hypot(
            float(r["x_corrected"]) - float(r["x_true"]),
            float(r["y_corrected"]) - float(r["y_true"]),
        )
        for r in rows[-3000:]
    )
    assert worst > 0.3
    # each stop's sigma consistent with its error (expectation 2 for the horizontal)
    assert 0.5 < a["stops_nees_h"] < 4.0
    assert not out["problems"]


def _table_with_point(tmp_path, shift=0.0):
    """A simulated survey's table with its last stay named END, the known point at its
    true coordinates (``shift`` m north of them: a wrong point)."""
    sim = tmp_path / "sim.csv"
    _figures(out=str(sim))
    rows = list(csv.DictReader(open(sim)))
    stop = max(i for i, r in enumerate(rows) if r["mark"] == "stop")
    k = stop + 500
    for r in rows:
        r["point"] = ""
    rows[k]["point"] = "END"
    path = tmp_path / "survey.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    x, y, z = (float(rows[k][c]) for c in ("x_true", "y_true", "z_true"))
    (tmp_path / "points.toml").write_text(
        f"[points.END]\nnorth = {x + shift}\nwest = {y}\nup = {z}\nsigma = 0.005\n"
    )
    return path, tmp_path / "points.toml"


def test_insd_adjust_writes_the_stops_and_the_closure(tmp_path, capsys):
    path, points = _table_with_point(tmp_path)
    stops = tmp_path / "stops.csv"
    assert (
        main(
            [
                "adjust",
                str(path),
                "--known-points",
                str(points),
                "--stops",
                str(stops),
                "--out",
                str(tmp_path / "adj.csv"),
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    a = out["adjustment"]
    assert a["stops"] == 17 and a["stops_max_h"] < 0.1 and len(a["closures"]) == 1
    table = list(csv.DictReader(open(stops)))
    assert len(table) == 17 and table[-1]["point"] == "END"
    assert list(table[0])[:9] == [
        "stop",
        "t_stop",
        "t_go",
        "northing",
        "westing",
        "elevation",
        "sigma_h",
        "sigma_v",
        "point",
    ]
    assert float(table[-1]["err_h"]) < 0.005
    # replayed with the daemon's 60 s of history, the closure reaches only the last stops
    assert (
        main(
            [
                "replay",
                str(path),
                "--known-points",
                str(points),
                "--json",
                "--out",
                str(tmp_path / "rep.csv"),
            ]
        )
        == 0
    )
    capsys.readouterr()


def test_a_wrong_known_point_is_a_blunder_said(tmp_path, capsys):
    path, points = _table_with_point(tmp_path, shift=3.0)
    assert main(["adjust", str(path), "--known-points", str(points), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (c,) = out["adjustment"]["closures"]
    assert c["test"] > c["bound"]
    said = [p for p in out["problems"] if p.startswith("known point END at t=")]
    assert said and "a blunder?" in said[0]


@pytest.mark.parametrize(
    "flags, says",
    [
        (["--strategy", "stop-and-go"], "the adjustment is the smoother's"),
    ],
)
def test_insd_adjust_refuses_what_it_cannot_adjust(tmp_path, capsys, flags, says):
    path, points = _table_with_point(tmp_path)
    assert main(["adjust", str(path), "--known-points", str(points), *flags]) == 2
    assert says in capsys.readouterr().err
    assert main(["adjust", str(tmp_path)]) == 2
    assert "no recording (no stream.rec)" in capsys.readouterr().err


def test_the_adjustment_study_tabulates_open_and_closed(tmp_path, capsys):
    assert (
        main(
            [
                "experiment",
                "adjust",
                "--out",
                str(tmp_path),
                "--routes",
                "paper",
                "--seeds",
                "1",
                "--no-figures",
            ]
        )
        == 0
    )
    md = capsys.readouterr().out
    rows = json.loads((tmp_path / "rows.json").read_text())["rows"]
    open_, closed = (next(r for r in rows if r["closed"] == c) for c in (False, True))
    assert closed["stops_max_h_m"] < 0.5 * open_["stops_max_h_m"]
    assert "| paper | closed on its end | 1 | 17 |" in md
    assert (tmp_path / "adjust.csv").read_text().startswith("route,seed,closed,by,stops,")
    assert main(["experiment", "adjust", "--out", str(tmp_path), "--routes", "nowhere"]) == 2


LOOP = """name = "loop"
bend_radius = 5.0
vertical_curve = 12.0
[[waypoint]]
x = 0.0
y = 0.0
z = 0.0
[[waypoint]]
x = 40.0
y = 0.0
z = 0.0
[[waypoint]]
x = 40.0
y = 40.0
z = 0.5
[[waypoint]]
x = 0.0
y = 40.0
z = 0.5
[[waypoint]]
x = 0.0
y = 0.0
z = 0.0
[[waypoint]]
x = 10.0
y = 0.0
z = 0.0
"""


def _loop_table(tmp_path, name="same:1"):
    """A square of 40 m whose last stop is its first one's place (10 m from the start),
    the last stay's point column saying so."""
    (tmp_path / "loop.toml").write_text(LOOP)
    sim = tmp_path / "sim.csv"
    stream_survey(NavConfig(), Scenario(route=str(tmp_path / "loop.toml"), seed=3), out=str(sim))
    rows = list(csv.DictReader(open(sim)))
    last = max(i for i, r in enumerate(rows) if r["mark"] == "stop")
    for r in rows:
        r["point"] = ""
    rows[last + 500]["point"] = name
    path = tmp_path / "loop.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return sim, path


def test_a_loop_closure_pulls_the_traverse_to_the_stop_it_returns_to(tmp_path, capsys):
    sim, path = _loop_table(tmp_path)
    assert main(["adjust", str(sim), "--json"]) == 0
    free = json.loads(capsys.readouterr().out)["adjustment"]
    assert main(["adjust", str(path), "--json"]) == 0
    a = json.loads(capsys.readouterr().out)["adjustment"]
    (loop,) = a["loops"]
    assert loop["stop_same"] == 1 and loop["misclosure_h"] > 0.1
    assert loop["residual_h"] < loop["misclosure_h"] / 3
    # seed 3: the worst stop 0.20 m without the closure, 0.10 m with it
    assert a["stops_max_h"] < 0.7 * free["stops_max_h"]
    # replayed, its samples would be handed out before the closure could move them
    assert main(["replay", str(path)]) == 2
    assert "closes loops (same:N" in capsys.readouterr().err


@pytest.mark.parametrize(
    "name, says",
    [
        ("same:x", "a loop closure names a stop by its number"),
        ("same:99", "same as stop 99: no such stop yet (stops 1..15)"),
    ],
)
def test_a_loop_closure_to_no_stop_is_an_error_naming_it(tmp_path, capsys, name, says):
    _, path = _loop_table(tmp_path, name)
    assert main(["adjust", str(path)]) == 2
    assert says in capsys.readouterr().err


def test_a_loop_closure_to_the_wrong_stop_is_refused_as_a_blunder(tmp_path, capsys):
    """Stop 8 is across the square, 30 m and more from where the survey ends: taken, it
    would pull the traverse there; the filter's test refuses it and says why."""
    _, path = _loop_table(tmp_path, "same:8")
    assert main(["adjust", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    (why,) = [p for p in out["problems"] if p.startswith("loop closure (same as stop 8)")]
    assert "refused" in why and "a wrong stop number?" in why and "chi-square" in why
    (loop,) = out["adjustment"]["loops"]
    assert loop["misclosure_h"] > 20 and loop["residual_h"] > 20  # nothing was applied
    assert out["adjustment"]["stops_max_h"] < 0.5


def test_the_gtsam_peer_adjusts_the_same_survey_and_insd_is_ahead():
    """GTSAM's factor graph (IMU preintegration, zero-velocity and zero-rate at the
    stays, the end's known point) on the very samples, marks and IMU description insd
    adjusted: scored at the same 17 stops of the paper's route (seed 1)."""
    pytest.importorskip("gtsam", reason="gtsam is not installed (pip install gtsam==4.3.0)")
    from daq.study.adjust import one

    ours, peer = one("paper", "paper", 1, True, 10.0, peer="")
    assert peer["by"].startswith("gtsam") and peer["stops"] == ours["stops"] == 17
    # seed 1: insd 0.050 m at its worst stop, GTSAM 0.056 m
    assert 0.02 < peer["stops_max_h_m"] < 0.15
    assert ours["stops_max_h_m"] <= peer["stops_max_h_m"]
    assert len(peer["_err_h"]) == 17 and max(peer["_err_h"]) == peer["stops_max_h_m"]
