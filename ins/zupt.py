"""The paper's zero-velocity update: linear drift removal over one segment.

Over a segment [t_n, T_n] the trailer starts and ends at rest, so the integrated
velocity v_n at T_n is pure error. Replacing the fixed-frame acceleration a(t) by
a(t) - v_n / (T_n - t_n) removes it: velocity loses v_n (t - t_n)/(T_n - t_n) and
position loses v_n (t - t_n)^2 / (2 (T_n - t_n)).
"""

from __future__ import annotations

import numpy as np


def correct_segment(t: np.ndarray, pos: np.ndarray, vel: np.ndarray):
    """Corrected (pos, vel, v_n) of a segment sampled at times ``t`` (s, (m,)),
    with positions ``pos`` and velocities ``vel`` (m, m/s, (m, 3), fixed frame).
    ``vel[0]`` is the velocity at the go (zero when the stay was held at rest)."""
    t0, t1 = t[0], t[-1]
    v_n = vel[-1] - vel[0]
    if t1 <= t0:
        return pos.copy(), vel.copy(), v_n
    tau = (t - t0)[:, None]
    span = t1 - t0
    return pos - v_n * (tau * tau / (2.0 * span)), vel - v_n * (tau / span), v_n
