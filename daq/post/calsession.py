"""Where a calibration's counts come from: a recording, a live board, or a simulated
board with known errors, and the guided six-position session on a live board
(``insd calibrate``, which only asks and prints)."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from hal.calfit import CalibrationError, face_up, fit_six_position, still_mask
from hal.calibration import Calibration
from hal.config import AXES
from hal.frames import FrameBlock

FACE_WORDS = {  # the face of the board that is up, in the words the crew is told
    "+x": "front end (+x) UP",
    "-x": "front end (+x) DOWN",
    "+y": "left side (+y) UP",
    "-y": "left side (+y) DOWN",
    "+z": "top (+z) UP, normal position",
    "-z": "top (+z) DOWN, upside down",
}
STILL_ENOUGH = 0.9  # a face's share of still samples (hal.calfit.still_mask) to be taken


def load_recording(path: str) -> tuple[np.ndarray, float | None]:
    """Counts (n, nch) and the rate if the file says."""
    p = Path(path)
    if p.suffix == ".npz":
        with np.load(p) as z:
            if "counts" not in z:
                raise CalibrationError(f"{path}: no 'counts' array (has {sorted(z.files)})")
            return z["counts"], float(z["rate_hz"]) if "rate_hz" in z else None
    if p.suffix == ".npy":
        return np.load(p), None
    from hal.protocol_binary import BinaryDecoder

    blk = BinaryDecoder().feed(p.read_bytes())
    return blk.counts, None


def fake_counts(
    cal: Calibration,
    sensor: str,
    rate: float,
    g_local: float,
    axis: str = "z",
    angle: float = 360.0,
) -> tuple[np.ndarray, Calibration]:
    """(counts, the board's true calibration) of a simulated board's session with known
    errors (``sensor`` accel: six positions; gyro: a turn of ``angle`` deg about ``axis``),
    through a pty and the real decoder."""
    from hal.config import CalibrationConfig
    from hal.fake import FakeBoard
    from hal.sim.calsessions import six_position_counts, turn_counts
    from hal.source import open_source

    d = cal.config.model_dump()
    d["accel"]["sensitivity"] = [5.12, 4.88, 5.07]
    d["accel"]["offset"] = [0.011, -0.018, 0.006]
    d["gyro"]["sensitivity"] = [0.1013, 0.0991, 0.1024]
    d["gyro"]["offset"] = [0.005, -0.002, 0.0004]
    true = Calibration(CalibrationConfig.model_validate(d))
    if sensor == "accel":
        counts = six_position_counts(true, g_local=g_local)
    else:
        counts = turn_counts(true, axis=axis, angle_deg=angle)
    si = true.apply(counts)
    t = np.arange(len(si)) / rate
    board = FakeBoard(np.column_stack([t, si]), [], true, rate)
    pty = board.serve_pty("binary", pace="fast", start=False)
    src = open_source({"kind": "serial", "port": pty.path})
    board.start()
    try:
        got, deadline = [], time.monotonic() + 30
        while sum(map(len, got)) < len(si) and time.monotonic() < deadline:
            got.append(src.read(10000, timeout=0.1))
    finally:
        board.stop.set()
        src.close()
        pty.close()
    return FrameBlock.concat(got).counts, true


def collect(src, seconds: float, rate: float, progress=None) -> np.ndarray:
    """``seconds`` of counts from an open source; ``progress(fraction)`` as they come."""
    n = int(seconds * rate)
    got, have = [], 0
    deadline = time.monotonic() + seconds * 3 + 2
    while have < n and time.monotonic() < deadline:
        b = src.read(n - have, timeout=0.2)
        got.append(b)
        have += len(b)
        if progress is not None:
            progress(have / n)
    if have < n:
        raise CalibrationError(f"board sent only {have} of {n} samples (check the port)")
    return FrameBlock.concat(got).counts


def guided_six_position(
    src, cal: Calibration, rate: float, seconds: float, g_local: float, ready, say, progress=None
):
    """The six-position accelerometer session on an open live source: for each face of
    ``hal.config.AXES`` in turn, ``ready(face)`` (the caller names it and waits for the
    board to rest), ``seconds`` of counts collected (``progress(fraction)``), and the face
    taken only if the board was still and that face was up; else ``say(why)`` and the
    face again. Returns ``hal.calfit.fit_six_position``'s (fitted config, report) with
    local gravity ``g_local`` (m/s^2)."""
    faces = {}
    for face in AXES:
        while True:
            ready(face)
            src.read(100000, timeout=0.05)  # drop what came while the board was handled
            counts = collect(src, seconds, rate, progress)
            si = cal.apply(counts)
            still = still_mask(si, rate).mean()
            seen = face_up(si[:, :3].mean(axis=0))
            if still < STILL_ENOUGH:
                say(f"the board moved ({100 * still:.0f} % still); again.")
            elif seen != face:
                say(f"that was {FACE_WORDS[seen]}; again.")
            else:
                faces[face] = cal.volts(counts[:, cal.config.accel.channels]).mean(axis=0)
                say(f"{face} done ({len(faces)}/6).")
                break
    return fit_six_position(cal.config, faces, g_local)
