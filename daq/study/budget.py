"""The bias error budget (paper fig. 9, table 4).

The paper's curves are open-loop: an accelerometer bias alpha_B gives the position
error alpha_B t^2/2 and a gyro bias omega_B the angle error omega_B t. Beside them
we put what the simulator and the navigator actually produce with only that
triad's constant bias switched on (every other error term off, a smooth road): the
trailer stands still for 10 s of alignment, then the navigator integrates
(nonstop, no bias correction, normal gravity so |g| does not absorb the vertical
bias) for 60 s more at rest.
"""

from __future__ import annotations

import numpy as np

from ins.config import Strategy
from ins.earth import G0 as G  # the budget's figures are in G

ALIGN_S, SPAN_S = 10.0, 60.0
# What the paper says fig. 9 shows at 60 s (section 4).
PAPER_60S = {
    "accel": ("m", (16.0, 70.0, 6.0)),
    "fog": ("deg", (3.2, 1.1, 0.3)),
    "vibration": ("deg", (47.0, 38.0, 5.0)),
}
TRIADS = ("accel", "fog", "vibration")


def _models(triad: str):
    from hal.sim.sensors import fog, ja5v, perfect, vibration_gyro

    if triad == "accel":
        return ja5v().only("bias"), perfect()
    return perfect(), (fog() if triad == "fog" else vibration_gyro()).only("bias")


def simulated(triad: str) -> dict:
    """Navigator errors at rest with only ``triad``'s bias: t (s, from the go),
    position error (n,3) m and attitude error (roll, pitch, yaw) (n,3) rad."""
    from hal.sim import simulate
    from ins.config import NavConfig
    from ins.survey import run_survey

    accel, gyro = _models(triad)
    sim = simulate(
        interval=None,
        align=ALIGN_S + SPAN_S + 1.0,
        gyro=gyro,
        accel=accel,
        seed=1,
        vibration=False,
    )
    keep = sim.t <= ALIGN_S + SPAN_S + 1e-9
    nav = NavConfig(strategy=Strategy.NONSTOP, bias_correction=False, gravity="normal")
    res = run_survey(sim.samples[keep], [("go", ALIGN_S)], nav, sim.earth)
    after = res.states.t >= ALIGN_S - 1e-9
    t = res.states.t[after] - ALIGN_S
    pos_err = res.states.pos[after] - sim.truth.r[keep][after]
    ang = res.states.euler()[after] - sim.truth.euler[keep][after]
    ang = (ang + np.pi) % (2 * np.pi) - np.pi
    return {"t": t, "pos": pos_err, "ang": ang, "bias": (accel if triad == "accel" else gyro).bias}


def analytic(triad: str, t: np.ndarray) -> dict:
    """Open-loop curves of the paper (alpha t^2/2 per axis, omega t per axis) and, for
    gyros, the position error (X, Y, Z) of the tilt they cause at rest, g omega t^3/6
    (small angles; the y gyro's along X, the x gyro's along -Y)."""
    accel, gyro = _models(triad)
    b = (accel if triad == "accel" else gyro).bias
    t = np.asarray(t, float)[:, None]
    if triad == "accel":
        return {"pos": b * t**2 / 2.0, "ang": None}
    # a positive x-rate bias rolls the platform right: gravity leaks into -Y; a
    # positive y-rate bias pitches it nose down: into +X; z only turns the heading
    tilt = G * t**3 / 6.0
    pos = np.hstack([b[1] * tilt, -b[0] * tilt, 0.0 * tilt])
    return {"ang": b * t, "pos": pos}


def budget() -> dict:
    """{triad: {"t", "sim": simulated(), "model": analytic()}}"""
    out = {}
    for triad in TRIADS:
        sim = simulated(triad)
        out[triad] = {"t": sim["t"], "sim": sim, "model": analytic(triad, sim["t"])}
    return out
