"""``insd calibrate`` on the fake board and on a recording."""

from __future__ import annotations

import numpy as np

from daq.cli import main
from hal.calibration import Calibration
from hal.fake_calibration import six_position_counts
from tests.test_hal_calibration import true_board


def test_calibrate_accel_from_a_recording_writes_a_valid_file(tmp_path, capsys):
    true = true_board()
    rec = tmp_path / "six.npz"
    np.savez(rec, counts=six_position_counts(true, g_local=9.7976), rate_hz=500.0)
    out = tmp_path / "cal.toml"
    assert (
        main(["calibrate", "accel", "--from", str(rec), "--g-local", "9.7976", "-o", str(out)]) == 0
    )
    fitted = Calibration.load(out).config.accel.sensitivity
    assert np.allclose(fitted, true.config.accel.sensitivity, rtol=1e-3)
    assert "sensitivity" in capsys.readouterr().out


def test_calibrate_gyro_on_the_fake_board(capsys):
    assert main(["calibrate", "gyro", "--fake", "--axis", "z"]) == 0
    assert "0.1024" in capsys.readouterr().out


def test_calibrate_reports_a_bad_recording(tmp_path, capsys):
    rec = tmp_path / "x.npz"
    np.savez(rec, nothing=np.zeros(3))
    assert main(["calibrate", "accel", "--from", str(rec)]) == 1
    assert "no 'counts'" in capsys.readouterr().err
