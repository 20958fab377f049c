"""insd experiment consistency: each preset's end-point NEES over seeds, the figures
insd simulate --imu PRESET --seed S --json reports."""

import json
import math

from daq.cli import main
from daq.study import consistency


def test_the_study_is_simulate_s_nees_per_preset_and_seed(capsys, tmp_path):
    rows = consistency.run(seeds=2, interval=30.0, instruments=["ja5v+fog", "tactical"])
    assert [(r["imu"], r["seed"]) for r in rows] == [
        ("ja5v+fog", 1),
        ("ja5v+fog", 2),
        ("tactical", 1),
        ("tactical", 2),
    ]
    assert main(["simulate", "--imu", "tactical", "--seed", "2", "--interval", "30", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert rows[3]["nees_h"] == sim["nees_h"] and rows[3]["nees_v"] == sim["nees_v"]
    assert sim["nees_h"] == sim["eps_h"] ** 2 / sim["sigma_h"] ** 2
    s = consistency.summarize(rows)
    fog = s[0]
    v = [rows[0]["nees_v"], rows[1]["nees_v"]]
    assert fog["nees_v_mean"] == sum(v) / 2 and fog["nees_v_median"] == sum(v) / 2
    assert fog["nees_v_within"] == (0.5 <= fog["nees_v_mean"] <= 2.0)
    text = consistency.report(s, "insd experiment consistency --seeds 2")
    assert "| tactical | 2 |" in text and "insd simulate --imu NAME --seed S" in text
    lo, hi = consistency._chi2_interval(5)
    assert math.isclose(lo, 0.166, abs_tol=0.01) and math.isclose(hi, 2.57, abs_tol=0.03)
    path = consistency.write_outputs(str(tmp_path), rows, s, "cmd")
    assert path.endswith("consistency.md") and (tmp_path / "rows.json").exists()


def test_an_unknown_preset_is_refused(capsys):
    assert main(["experiment", "consistency", "--instruments", "banana"]) == 2
    err = capsys.readouterr().err
    assert "banana" in err and "ja5v+fog" in err and "mems" in err
