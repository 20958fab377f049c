"""``insd calibrate`` on the fake board and on a recording."""

from __future__ import annotations

import numpy as np

from daq.cli import main
from hal.calibration import Calibration
from hal.sim.calsessions import six_position_counts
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


def test_guided_accel_calibration_on_a_live_board_over_a_pty(tmp_path, monkeypatch, capsys):
    """The guided six-position procedure against a board streaming binary frames on a
    real pty in real time; the operator (``input``) turns the board to each face asked
    for, but first puts the wrong face up, which the procedure must catch."""
    import builtins
    import threading
    import time

    from hal.config import AXES
    from hal.protocol_binary import encode_frames
    from hal.pty import PtyPair

    true = true_board()
    g = 9.7976
    faces = {
        f: six_position_counts(true, g_local=g, hold_s=1.0, order=(f,), seed=i)
        for i, f in enumerate(AXES)
    }
    shown = ["+z"]  # the face up right now
    stop = threading.Event()
    pty = PtyPair()

    def board():
        k = 0
        while not stop.is_set():
            c = faces[shown[0]]
            idx = np.arange(k, k + 10)
            pty.write(encode_frames(idx % 65536, np.zeros(10, np.uint8), c[idx % len(c)]))
            k += 10
            time.sleep(0.02)  # 500 Hz

    presented = iter(["-z", *AXES])  # wrong face first, then as asked

    def operator(prompt=""):
        shown[0] = next(presented)
        time.sleep(0.05)  # frames of the old face drain before the procedure reads
        return ""

    monkeypatch.setattr(builtins, "input", operator)
    th = threading.Thread(target=board, daemon=True)
    th.start()
    out = tmp_path / "cal.toml"
    try:
        rc = main(
            [
                "calibrate",
                "accel",
                "--port",
                pty.path,
                "--seconds",
                "0.5",
                "--g-local",
                str(g),
                "-o",
                str(out),
            ]
        )
    finally:
        stop.set()
        th.join(2.0)
        pty.close()
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "that was top (+z) DOWN" in text and "again" in text  # the wrong face, caught
    assert text.count(" done (") == 6
    fitted = Calibration.load(out).config.accel
    assert np.allclose(fitted.sensitivity, true.config.accel.sensitivity, rtol=1e-3)
    assert np.allclose(fitted.offset, true.config.accel.offset, atol=2e-3)
