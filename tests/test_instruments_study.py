"""insd experiment instruments: the table, the figure, and what it measures."""

import csv

from daq.cli import main


def test_instruments_writes_the_table_and_the_figure(tmp_path, capsys):
    out = tmp_path / "exp"
    assert (
        main(
            [
                "experiment",
                "instruments",
                "--out",
                str(out),
                "--seeds",
                "1",
                "--intervals",
                "10",
                "--instruments",
                "perfect,fog",
            ]
        )
        == 0
    )
    md = capsys.readouterr().out
    assert md.startswith("### Stops every 10 m: median eps_h over 1 seeds (m)")
    rows = list(csv.DictReader(open(out / "instruments.csv")))
    assert {r["instrument"] for r in rows} == {"perfect", "ja5v+fog (paper)"}
    assert len(rows) == 2 * 5  # each method
    eps = {(r["instrument"], r["method"]): float(r["eps_h_median_m"]) for r in rows}
    # perfect sensors: the paper's ZUPT removes nothing; the paper's instrument: its
    # bias correction is what makes the paper's method work
    assert eps["perfect", "paper, bias corr."] < 1e-2
    assert (
        eps["ja5v+fog (paper)", "paper, no bias corr."]
        > 5 * eps["ja5v+fog (paper)", "paper, bias corr."]
    )
    assert (out / "instruments.png").stat().st_size > 20000
    assert "| perfect |" in (out / "instruments.md").read_text()


def test_instruments_refuses_an_unknown_preset(tmp_path, capsys):
    assert main(["experiment", "instruments", "--out", str(tmp_path), "--instruments", "nope"]) == 2
    assert (
        "--instruments nope: none of ja5v+fog, ja5v+vibration, tactical, mems, perfect"
    ) in capsys.readouterr().err


def test_mems_hand_cart_the_smoother_beats_the_paper_twice_over():
    # issue 11's target: stops every 10 m, 2 s stays, 1 m/s, the mems preset. The
    # detector misses the cart's gentle start and end: refinement may only move a go
    # earlier and a stop later, never into the motion
    from hal.sim import simulate
    from ins import metrics
    from ins.config import NavConfig
    from ins.imupresets import preset_spec
    from ins.stationarity import refine_marks
    from ins.survey import run_survey

    sim = simulate(
        route="paper", speed=1.0, interval=10.0, stay=2.0, gyro="mems", accel="mems", seed=3
    )
    spec = preset_spec("mems", "mems")
    refined, _ = refine_marks(sim.samples, list(sim.marks), NavConfig(imu=spec))
    for (kind, pressed), (_, t) in zip(sim.marks, refined, strict=True):
        assert t <= pressed if kind == "go" else t >= pressed
    eps = {}
    for name, fields in (
        ("paper", {"strategy": "stop-and-go", "bias_correction": True}),
        ("smoother", {"strategy": "smoother"}),
    ):
        r = run_survey(sim.samples, list(sim.marks), NavConfig(imu=spec, **fields), sim.earth)
        k = r.end_index(sim.marks)
        eps[name] = metrics.eps_h(r.corrected[k], sim.truth.r[k])
    assert eps["smoother"] * 2 < eps["paper"], eps
