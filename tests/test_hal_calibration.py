"""Calibration model and procedures, checked on boards with known errors."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from hal.calfit import (
    CalibrationError,
    fit_accel_from_counts,
    fit_gyro_bias,
    fit_gyro_scale,
    fit_six_position,
)
from hal.calibration import DEFAULT_PATH, Calibration
from hal.config import CalibrationConfig, TriadConfig
from hal.sim.calsessions import six_position_counts, turn_counts

G_TOKYO = 9.7976


def true_board(sens=(5.15, 4.85, 5.08), off=(0.012, -0.02, 0.004), mis=1.5e-3, gsens=None):
    """A board whose accelerometers are off by up to +-3 % (the JA-5V tolerance)."""
    M = np.eye(3) + mis * np.array([[0, 1, -0.5], [0.3, 0, 1], [-1, 0.7, 0]])
    return Calibration(
        CalibrationConfig(
            accel=TriadConfig(
                channels=[0, 1, 2],
                sensitivity=list(sens),
                offset=list(off),
                misalignment=M.tolist(),
            ),
            gyro=TriadConfig(
                channels=[3, 4, 5],
                sensitivity=list(gsens or (0.103, 0.097, 0.1021)),
                offset=[0.0053, -0.0018, 0.0004],
            ),
        )
    )


def test_default_file_is_the_nominal_board():
    cal = Calibration.load()
    assert DEFAULT_PATH.exists()
    counts = cal.to_counts([[0, 0, 9.80665, 0, 0, math.radians(10)]])
    # 1 G at 5 V/G is 5 V = half of the +-10 V full scale
    assert counts[0, 2] == pytest.approx(2**22, abs=1)
    assert cal.apply(counts)[0, 5] == pytest.approx(math.radians(10), rel=1e-6)


def test_apply_inverts_to_counts_within_adc_resolution():
    cal = true_board()
    rng = np.random.default_rng(1)
    si = np.hstack([rng.normal(0, 5, (1000, 3)), rng.normal(0, 0.4, (1000, 3))])
    back = cal.apply(cal.to_counts(si))
    assert np.all(np.abs(back - si) <= cal.resolution() / 2 + 1e-12)


def test_axis_map_and_sign():
    cfg = CalibrationConfig(
        accel=TriadConfig(channels=[2, 0, 1], sensitivity=[5, 5, 5], axis=["-y", "+z", "+x"]),
        gyro=TriadConfig(channels=[3, 4, 5], sensitivity=[0.1] * 3),
    )
    cal = Calibration(cfg)
    counts = np.zeros((1, 6))
    counts[0, 2] = 2**22  # channel 2 = sensor 0 = -y, +1 G
    assert cal.apply(counts)[0, :3] == pytest.approx([0, -9.80665, 0])


def test_bad_calibration_file_names_the_field(tmp_path):
    p = tmp_path / "c.toml"
    p.write_text(
        "[accel]\nchannels=[0,1,2]\nsensitivity=[5,5,5]\naxis=['+x','+x','+z']\n"
        "[gyro]\nchannels=[3,4,5]\nsensitivity=[0.1,0.1,0.1]\n"
    )
    with pytest.raises(ValidationError, match="accel.axis"):
        Calibration.load(p)
    p.write_text(p.read_text().replace("'+x','+x'", "'+x','+y'") + "senstivity = 1\n")
    with pytest.raises(ValidationError, match="gyro.senstivity"):
        Calibration.load(p)


def test_six_position_recovers_sensitivity_within_0_1_percent():
    true = true_board()
    counts = six_position_counts(true, g_local=G_TOKYO, seed=4)
    fitted, report = fit_accel_from_counts(Calibration.load(), counts, g_local=G_TOKYO)
    sens = np.array(fitted.accel.sensitivity)
    err = np.abs(sens / np.array(true.config.accel.sensitivity) - 1)
    assert err.max() < 1e-3, report
    assert np.allclose(fitted.accel.offset, true.config.accel.offset, atol=2e-4)
    assert np.allclose(fitted.accel.misalignment, true.config.accel.misalignment, atol=2e-4)
    # and the fitted calibration measures gravity right
    still = Calibration(fitted).apply(true.to_counts([[0, 0, G_TOKYO, 0, 0, 0]]))
    assert still[0, :3] == pytest.approx([0, 0, G_TOKYO], abs=2e-3)


def test_six_position_fixes_a_reversed_axis_and_says_so():
    true = Calibration(
        true_board().config.model_copy(
            update={
                "accel": true_board().config.accel.model_copy(update={"axis": ["+x", "-y", "+z"]})
            }
        )
    )
    faces = {}
    for face in ("+x", "-x", "+y", "-y", "+z", "-z"):
        si = np.zeros((1, 6))
        si[0, "xyz".index(face[1])] = 9.80665 * (1 if face[0] == "+" else -1)
        faces[face] = true.volts(true.to_counts(si)[0, :3])
    fitted, report = fit_six_position(Calibration.load().config, faces)
    assert fitted.accel.axis == ["+x", "-y", "+z"]
    assert "sign was wrong" in str(report)


def test_six_position_needs_every_face():
    counts = six_position_counts(true_board(), order=("+x", "-x", "+y", "+z", "-z"))
    with pytest.raises(CalibrationError, match=r"missing \['-y'\]"):
        fit_accel_from_counts(Calibration.load(), counts)


def test_gyro_scale_from_a_full_turn_and_bias_from_standstill():
    true = true_board()
    nominal = Calibration.load()
    counts = turn_counts(true, axis="z", angle_deg=360.0)
    fitted, report = fit_gyro_scale(nominal, counts, axis="z", angle_deg=360.0)
    assert fitted.gyro.sensitivity[2] == pytest.approx(true.config.gyro.sensitivity[2], rel=1e-3)
    assert fitted.gyro.offset[2] == pytest.approx(
        true.config.gyro.offset[2] + 0.1021 * math.degrees(7.292115e-5 * 0.58), abs=2e-5
    )
    still = turn_counts(true, turn_s=0.0, still_s=3.0)
    bias, _ = fit_gyro_bias(nominal, still)
    assert bias.gyro.offset[0] == pytest.approx(true.config.gyro.offset[0], abs=6e-5)


def test_gyro_scale_refuses_a_recording_that_never_stands_still():
    counts = turn_counts(true_board(), still_s=0.2)
    with pytest.raises(CalibrationError, match="standstill"):
        fit_gyro_scale(Calibration.load(), counts)


def test_counts_are_integers_with_enough_channels_and_room_to_write():
    cal = Calibration()
    for bad in (0.25, np.nan, 2.0**40):  # volts or SI by mistake, a NaN, a wrapped value
        with pytest.raises(ValueError, match="whole ADC counts"):
            cal.apply(np.full((3, 6), bad))
    with pytest.raises(ValueError, match="whole ADC counts"):
        cal.apply(np.full((3, 6), 1 << 40, np.int64))
    assert np.array_equal(cal.apply(np.full((3, 6), 4.0)), cal.apply(np.full((3, 6), 4)))
    with pytest.raises(ValueError, match="channels"):
        cal.apply(np.zeros((3, 2), np.int32))
    with pytest.raises(ValueError, match="no room"):
        cal.apply_into(np.zeros((3, 6), np.int32), np.empty((3, 6)), 1)
    c = np.arange(18, dtype=np.int64).reshape(3, 6) * 1000  # any integer dtype
    assert np.array_equal(cal.apply(c), cal.apply(c.astype(np.int32)))
