"""Calibration: raw counts -> volts -> SI in the body frame, and its inverse.

Output columns are always ``[ax, ay, az, gx, gy, gz]``: specific force in m/s^2 and
angular rate in rad/s, body frame (x forward, y left, z up). The model of each
triad (accelerometers, gyros), from :class:`hal.config.TriadConfig`::

    volts = counts * vref / 2**(bits-1)
    u_i   = (volts[channel_i] - offset_i) / sensitivity_i        # G or deg/s
    b[axis_i] = sign_i * u_i * unit                                # SI, body axes
    si    = misalignment @ b

It is affine, so it is precomputed into ``si = G @ counts + h`` per triad, and
inverted exactly for the fake board (:meth:`Calibration.to_counts`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hal import affine
from hal.config import CalibrationConfig, TriadConfig

DEG = math.pi / 180.0
DEFAULT_PATH = Path(__file__).resolve().parent / "data" / "calibration.toml"  # shipped

NOMINAL = CalibrationConfig.load(DEFAULT_PATH)
"""The nominal calibration: the JA-5V's 5 V/G and the gyros' 0.1 V/(deg/s), shipped."""


def axis_matrix(axes: list[str]) -> np.ndarray:
    """Signed permutation P with ``body = P @ sensor`` for axes like ``["+x", "-z", "+y"]``."""
    P = np.zeros((3, 3))
    for i, a in enumerate(axes):
        P["xyz".index(a[1]), i] = 1.0 if a[0] == "+" else -1.0
    return P


class Calibration:
    """A loaded calibration; ``apply(counts) -> (n, 6) SI``."""

    def __init__(self, config: CalibrationConfig = NOMINAL):
        self.config = config
        self.volts_per_count = config.adc.vref / 2 ** (config.adc.bits - 1)
        self.nch_min = 1 + max(config.accel.channels + config.gyro.channels)
        # the triads' maps (accelerometers, gyros) stacked, as hal.affine takes them:
        # channels (2, 3), G (2, 3, 3) SI per count, h (2, 3) SI
        maps = [self._triad(config.accel, config.g), self._triad(config.gyro, DEG)]
        self._chans = np.array([ch for ch, _, _ in maps], dtype=np.int32)
        self._G = np.array([G for _, G, _ in maps])
        self._h = np.array([h for _, _, h in maps])

    @classmethod
    def load(cls, path: str | Path | None = None) -> Calibration:
        """From a TOML file (``None``: the nominal calibration)."""
        return cls(NOMINAL if path is None else CalibrationConfig.load(path))

    def _triad(self, t: TriadConfig, unit: float):
        P = axis_matrix(t.axis)
        M = np.asarray(t.misalignment, dtype=float)
        D = np.diag(unit / np.asarray(t.sensitivity, dtype=float))
        G = M @ P @ D  # volts (sensor order) -> SI body
        h = -G @ np.asarray(t.offset, dtype=float)
        return np.asarray(t.channels), G * self.volts_per_count, h

    def volts(self, counts: np.ndarray) -> np.ndarray:
        """ADC counts -> volts (float64, same shape)."""
        return np.asarray(counts, dtype=np.float64) * self.volts_per_count

    def apply(self, counts: np.ndarray) -> np.ndarray:
        """(n, nch) counts -> (n, 6) float64 ``[ax, ay, az, gx, gy, gz]`` (m/s^2, rad/s)."""
        counts = self._counts(counts)
        out = np.empty((counts.shape[0], 6))
        affine.triads(counts, self._chans, self._G, self._h, out, 0)
        return out

    def apply_into(self, counts: np.ndarray, out: np.ndarray, col: int = 0) -> None:
        """:meth:`apply` written to ``out[:, col:col + 6]`` (float64, n rows): no array
        made, for the live loop (``daq.daemon.pipeline``: the columns after the time)."""
        counts = self._counts(counts)
        if out.shape[0] != counts.shape[0] or out.shape[1] < col + 6 or col < 0:
            raise ValueError(
                f"out: {out.shape} has no room for {counts.shape[0]} rows "
                f"of 6 columns from column {col}"
            )
        affine.triads(counts, self._chans, self._G, self._h, out, col)

    def _counts(self, counts) -> np.ndarray:
        """ADC counts as int32 (n, nch), checked: enough channels, and whole numbers that
        int32 holds (any integer or float array of them is taken; a fraction, a NaN or a
        value beyond int32 is refused: volts or SI passed by mistake, or a wrapped
        value)."""
        counts = np.atleast_2d(counts)
        if counts.shape[1] < self.nch_min:
            raise ValueError(
                f"calibration needs {self.nch_min} channels, frames have {counts.shape[1]}"
            )
        if counts.dtype == np.int32:  # the frames' own: nothing to check
            return counts
        if counts.dtype.kind not in "iuf":
            raise TypeError(f"counts: whole ADC counts expected, not {counts.dtype}")
        with np.errstate(invalid="ignore"):  # a NaN's cast: refused just below
            c32 = counts.astype(np.int32)
        if not np.array_equal(c32, counts):
            raise ValueError(
                "counts: whole ADC counts expected (int32); these have "
                "fractions, NaN or values beyond it (volts or SI?)"
            )
        return c32

    def to_counts(self, si: np.ndarray, nch: int = 6) -> np.ndarray:
        """The inverse: (n, 6) SI -> (n, nch) int32 counts (rounded, clipped to 24 bits)."""
        si = np.atleast_2d(np.asarray(si, dtype=np.float64))
        out = np.zeros((si.shape[0], nch), dtype=np.int32)
        lim = 2 ** (self.config.adc.bits - 1)
        for k, (ch, G, h) in enumerate(zip(self._chans, self._G, self._h, strict=True)):
            c = np.linalg.solve(G, (si[:, 3 * k : 3 * k + 3] - h).T).T
            out[:, ch] = np.clip(np.rint(c), -lim, lim - 1).astype(np.int32)
        return out

    def resolution(self) -> np.ndarray:
        """SI change per output column when every channel moves by one count: twice the
        worst-case rounding error of :meth:`to_counts`."""
        return np.abs(self._G).sum(axis=2).ravel()

    def to_toml(self, header: str = "") -> str:
        """The calibration as a TOML document (what ``insd calibrate`` writes)."""
        return dump_toml(self.config, header)

    def save(self, path: str | Path, header: str = "") -> None:
        Path(path).write_text(self.to_toml(header))


def _fmt(x) -> str:
    if isinstance(x, list):
        return "[" + ", ".join(_fmt(v) for v in x) + "]"
    if isinstance(x, str):
        return f'"{x}"'
    if isinstance(x, float):
        return repr(float(x))
    return str(x)


def dump_toml(cfg: CalibrationConfig, header: str = "") -> str:
    """TOML text of a calibration (the subset of TOML our models need)."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    d = cfg.model_dump()
    lines.append(f"g = {_fmt(d['g'])}")
    for sec in ("adc", "accel", "gyro"):
        lines += ["", f"[{sec}]"] + [f"{k} = {_fmt(v)}" for k, v in d[sec].items()]
    return "\n".join(lines) + "\n"
