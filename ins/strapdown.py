"""The strap-down kernel: one integration step per sample (compiled by numba, or
plain Python on a lean daemon: see ``ins.jit``).

State vector (float64[18]), all in the fixed frame Σ(XYZ) unless noted:
  0:4   q      attitude quaternion [w, x, y, z], body to fixed
  4:7   v      velocity relative to the Earth, m/s
  7:10  r      position, m
  10    t      time of the previous accepted sample, s
  11:14 f      previous bias-corrected specific force, body frame, m/s^2
  14:17 w      previous bias-corrected angular rate, body frame, rad/s
  17    primed 1.0 once a previous sample is held (0.0 at the start of a segment)

Per step, from sample k-1 to k (dt = t_k - t_{k-1}):
- attitude: the body rotation vector from the trapezoid of the two rates plus the
  coning term (1/12) w_{k-1} x w_k dt^2 (exact for a rate linear in time), then the
  frame's own rotation by the Earth rate removed: q_k = exp(-Ω dt) ⊗ q_{k-1} ⊗ exp(θ);
- velocity: the trapezoid of C f at both ends (second order, which subsumes the
  sculling term at this rate), plus gravity g(r) and Coriolis -2 Ω x v evaluated at
  the midpoint of a predictor step;
- position: the trapezoid of the two velocities.

Each operation runs in the same order whatever the batch split, so feeding samples
one at a time or all at once gives bit-identical states.
"""

from __future__ import annotations

import math

import numpy as np

from .jit import kernel

STATE_SIZE = 18
OUT_COLS = 19  # t, r(3), v(3), q(4), accepted (1.0/0.0), the raw sample (7)

FLAG_REJECTED = 1  # NaN/inf in the sample: not integrated
FLAG_BACKWARDS = 2  # time not after the previous sample: not integrated
FLAG_GAP = 4  # time step longer than the allowed gap: integrated, but untrustworthy


def new_state() -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    s[0] = 1.0
    s[10] = -np.inf
    return s


@kernel(cache=True, nogil=True)
def _write(out, i, t, s, raw, accepted):
    out[i, 0] = t
    out[i, 11] = accepted
    for j in range(7):
        out[i, 12 + j] = raw[j]
    for j in range(3):
        out[i, 1 + j] = s[7 + j]
        out[i, 4 + j] = s[4 + j]
    for j in range(4):
        out[i, 7 + j] = s[j]


@kernel(cache=True, nogil=True)
def integrate(state, params, bias, samples, out, flags, max_gap):
    """Integrate ``samples`` (n, 7: t, f body m/s^2, w body rad/s) from ``state``.

    ``params`` is ``Earth.params()``: Ω (3), |g0| (1), gravity gradient (9).
    ``bias`` holds accelerometer (0:3) and gyro (3:6) biases to subtract.
    Writes one row of ``out`` (t, r, v, q, accepted, raw sample: OUT_COLS) and one
    ``flags`` byte per sample.
    Returns the number of samples flagged.
    """
    ox, oy, oz = params[0], params[1], params[2]
    g0 = params[3]
    G = params[4:13]
    nflag = 0
    for i in range(samples.shape[0]):
        t = samples[i, 0]
        fx = samples[i, 1] - bias[0]
        fy = samples[i, 2] - bias[1]
        fz = samples[i, 3] - bias[2]
        wx = samples[i, 4] - bias[3]
        wy = samples[i, 5] - bias[4]
        wz = samples[i, 6] - bias[5]
        fl = 0
        if not (
            math.isfinite(t)
            and math.isfinite(fx)
            and math.isfinite(fy)
            and math.isfinite(fz)
            and math.isfinite(wx)
            and math.isfinite(wy)
            and math.isfinite(wz)
        ):
            fl = FLAG_REJECTED
        elif t <= state[10]:
            fl = FLAG_BACKWARDS
        if fl != 0:
            flags[i] = fl
            nflag += 1
            _write(out, i, state[10], state, samples[i], 0.0)
            continue
        if state[17] == 0.0:
            # first sample of a segment: nothing to integrate yet
            state[10] = t
            state[11], state[12], state[13] = fx, fy, fz
            state[14], state[15], state[16] = wx, wy, wz
            state[17] = 1.0
            flags[i] = 0
            _write(out, i, t, state, samples[i], 1.0)
            continue
        dt = t - state[10]
        if dt > max_gap:
            fl = FLAG_GAP
            nflag += 1
        flags[i] = fl
        px, py, pz = state[11], state[12], state[13]
        qx0, qy0, qz0 = state[14], state[15], state[16]

        # --- attitude: body rotation vector with coning term
        d2 = dt * dt / 12.0
        tx = 0.5 * (qx0 + wx) * dt + d2 * (qy0 * wz - qz0 * wy)
        ty = 0.5 * (qy0 + wy) * dt + d2 * (qz0 * wx - qx0 * wz)
        tz = 0.5 * (qz0 + wz) * dt + d2 * (qx0 * wy - qy0 * wx)
        a2 = tx * tx + ty * ty + tz * tz
        if a2 < 1e-16:
            cb = 1.0 - a2 / 8.0
            sb = 0.5 - a2 / 48.0
        else:
            a = math.sqrt(a2)
            cb = math.cos(0.5 * a)
            sb = math.sin(0.5 * a) / a
        bw, bx, by, bz = cb, sb * tx, sb * ty, sb * tz
        # Earth-frame rotation: exp(-Ω dt)
        ex, ey, ez = -ox * dt, -oy * dt, -oz * dt
        e2 = ex * ex + ey * ey + ez * ez
        ce = 1.0 - e2 / 8.0
        se = 0.5 - e2 / 48.0
        ew, ex, ey, ez = ce, se * ex, se * ey, se * ez

        q0w, q0x, q0y, q0z = state[0], state[1], state[2], state[3]
        # m = q_old ⊗ b
        mw = q0w * bw - q0x * bx - q0y * by - q0z * bz
        mx = q0w * bx + q0x * bw + q0y * bz - q0z * by
        my = q0w * by - q0x * bz + q0y * bw + q0z * bx
        mz = q0w * bz + q0x * by - q0y * bx + q0z * bw
        # q = e ⊗ m
        nw = ew * mw - ex * mx - ey * my - ez * mz
        nx = ew * mx + ex * mw + ey * mz - ez * my
        ny = ew * my - ex * mz + ey * mw + ez * mx
        nz = ew * mz + ex * my - ey * mx + ez * mw
        inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        nw *= inv
        nx *= inv
        ny *= inv
        nz *= inv

        # --- specific force in the fixed frame at both ends
        c00 = 1 - 2 * (q0y * q0y + q0z * q0z)
        c01 = 2 * (q0x * q0y - q0w * q0z)
        c02 = 2 * (q0x * q0z + q0w * q0y)
        c10 = 2 * (q0x * q0y + q0w * q0z)
        c11 = 1 - 2 * (q0x * q0x + q0z * q0z)
        c12 = 2 * (q0y * q0z - q0w * q0x)
        c20 = 2 * (q0x * q0z - q0w * q0y)
        c21 = 2 * (q0y * q0z + q0w * q0x)
        c22 = 1 - 2 * (q0x * q0x + q0y * q0y)
        f0x = c00 * px + c01 * py + c02 * pz
        f0y = c10 * px + c11 * py + c12 * pz
        f0z = c20 * px + c21 * py + c22 * pz
        c00 = 1 - 2 * (ny * ny + nz * nz)
        c01 = 2 * (nx * ny - nw * nz)
        c02 = 2 * (nx * nz + nw * ny)
        c10 = 2 * (nx * ny + nw * nz)
        c11 = 1 - 2 * (nx * nx + nz * nz)
        c12 = 2 * (ny * nz - nw * nx)
        c20 = 2 * (nx * nz - nw * ny)
        c21 = 2 * (ny * nz + nw * nx)
        c22 = 1 - 2 * (nx * nx + ny * ny)
        f1x = c00 * fx + c01 * fy + c02 * fz
        f1y = c10 * fx + c11 * fy + c12 * fz
        f1z = c20 * fx + c21 * fy + c22 * fz
        dvx = 0.5 * (f0x + f1x) * dt
        dvy = 0.5 * (f0y + f1y) * dt
        dvz = 0.5 * (f0z + f1z) * dt

        vx, vy, vz = state[4], state[5], state[6]
        rx, ry, rz = state[7], state[8], state[9]
        # predictor: gravity and Coriolis at the start of the step
        gx = G[0] * rx + G[1] * ry + G[2] * rz
        gy = G[3] * rx + G[4] * ry + G[5] * rz
        gz = -g0 + G[6] * rx + G[7] * ry + G[8] * rz
        ax = gx - 2.0 * (oy * vz - oz * vy)
        ay = gy - 2.0 * (oz * vx - ox * vz)
        az = gz - 2.0 * (ox * vy - oy * vx)
        pvx = vx + dvx + ax * dt
        pvy = vy + dvy + ay * dt
        pvz = vz + dvz + az * dt
        # corrector at the midpoint
        mvx, mvy, mvz = 0.5 * (vx + pvx), 0.5 * (vy + pvy), 0.5 * (vz + pvz)
        mrx, mry, mrz = rx + 0.5 * mvx * dt, ry + 0.5 * mvy * dt, rz + 0.5 * mvz * dt
        gx = G[0] * mrx + G[1] * mry + G[2] * mrz
        gy = G[3] * mrx + G[4] * mry + G[5] * mrz
        gz = -g0 + G[6] * mrx + G[7] * mry + G[8] * mrz
        ax = gx - 2.0 * (oy * mvz - oz * mvy)
        ay = gy - 2.0 * (oz * mvx - ox * mvz)
        az = gz - 2.0 * (ox * mvy - oy * mvx)
        nvx = vx + dvx + ax * dt
        nvy = vy + dvy + ay * dt
        nvz = vz + dvz + az * dt

        state[0], state[1], state[2], state[3] = nw, nx, ny, nz
        state[4], state[5], state[6] = nvx, nvy, nvz
        state[7] = rx + 0.5 * (vx + nvx) * dt
        state[8] = ry + 0.5 * (vy + nvy) * dt
        state[9] = rz + 0.5 * (vz + nvz) * dt
        state[10] = t
        state[11], state[12], state[13] = fx, fy, fz
        state[14], state[15], state[16] = wx, wy, wz
        _write(out, i, t, state, samples[i], 1.0)
    return nflag


@kernel(cache=True, nogil=True)
def screen(samples, t_last, t_clean, ok):
    """Screen a batch for rejected samples without integrating it.

    Writes ``ok[i]`` (sample finite and later than every earlier accepted one) and
    ``t_clean[i]``, a non-decreasing time for locating marks (the last accepted
    time where a sample is rejected). Returns the last accepted time and the
    number of samples rejected.
    """
    nbad = 0
    for i in range(samples.shape[0]):
        good = True
        for j in range(7):
            if not math.isfinite(samples[i, j]):
                good = False
                break
        t = samples[i, 0]
        if good and t <= t_last:
            good = False
        if good:
            t_last = t
        else:
            nbad += 1
        ok[i] = good
        t_clean[i] = t_last
    return t_last, nbad
