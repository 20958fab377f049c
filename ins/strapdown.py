"""The strap-down kernel: one integration step per sample (a compiled module, see
``ins.kernels``).

The slots of the vectors it reads (the state: attitude, velocity, position, the
previous sample; a sample's columns; the biases; ``Earth.params()``) are named in
``ins.state``.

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

import numpy as np

from . import state as _s
from .state import OUT_COLS, STATE_SIZE

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython

if cython.compiled:
    from cython.cimports.libc.math import cos, fabs, isfinite, sin, sqrt
else:
    from math import cos, fabs, isfinite, sin, sqrt

__all__ = [
    "OUT_COLS",
    "STATE_SIZE",
    "beyond",
    "integrate",
    "new_state",
    "quat_matrices",
    "quat_products",
    "screen",
]

# the slots of ins.state as C integers (compiled, a Python global costs a lookup)
Q0 = cython.declare(cython.Py_ssize_t, _s.Q0)
V0 = cython.declare(cython.Py_ssize_t, _s.V0)
R0 = cython.declare(cython.Py_ssize_t, _s.R0)
T = cython.declare(cython.Py_ssize_t, _s.T)
F0 = cython.declare(cython.Py_ssize_t, _s.F0)
W0 = cython.declare(cython.Py_ssize_t, _s.W0)
PRIMED = cython.declare(cython.Py_ssize_t, _s.PRIMED)
O_T = cython.declare(cython.Py_ssize_t, _s.O_T)
O_R0 = cython.declare(cython.Py_ssize_t, _s.O_R0)
O_V0 = cython.declare(cython.Py_ssize_t, _s.O_V0)
O_Q0 = cython.declare(cython.Py_ssize_t, _s.O_Q0)
O_OK = cython.declare(cython.Py_ssize_t, _s.O_OK)
O_RAW0 = cython.declare(cython.Py_ssize_t, _s.O_RAW0)
ST = cython.declare(cython.Py_ssize_t, _s.ST)
SF0 = cython.declare(cython.Py_ssize_t, _s.SF0)
SW0 = cython.declare(cython.Py_ssize_t, _s.SW0)
SAMPLE_COLS = cython.declare(cython.Py_ssize_t, _s.SAMPLE_COLS)
BA0 = cython.declare(cython.Py_ssize_t, _s.BA0)
BG0 = cython.declare(cython.Py_ssize_t, _s.BG0)
E_OMEGA0 = cython.declare(cython.Py_ssize_t, _s.E_OMEGA0)
E_GAMMA = cython.declare(cython.Py_ssize_t, _s.E_GAMMA)
E_GRAD0 = cython.declare(cython.Py_ssize_t, _s.E_GRAD0)

FLAG_REJECTED = 1  # NaN/inf in the sample: not integrated
FLAG_BACKWARDS = 2  # time not after the previous sample: not integrated
FLAG_GAP = 4  # a time step longer than the allowed gap: integrated, but untrustworthy
_REJECTED = cython.declare(cython.int, FLAG_REJECTED)
_BACKWARDS = cython.declare(cython.int, FLAG_BACKWARDS)
_GAP = cython.declare(cython.int, FLAG_GAP)


def new_state() -> np.ndarray:
    s = np.zeros(STATE_SIZE)
    s[_s.Q0] = 1.0
    s[_s.T] = -np.inf
    return s


# ---------------------------------------------------------------- quaternions
# The one quaternion product and rotation matrix of ins/: the kernel's step below, the
# filter's (ins.eskf cimports them: ins/strapdown.pxd) and, over arrays, ins.attitude's
# (quat_products, quat_matrices). Here, where the step is, they are inlined into it.
@cython.cfunc
@cython.inline
@cython.nogil
@cython.exceptval(check=False)
def quat_product(
    aw: cython.double,
    ax: cython.double,
    ay: cython.double,
    az: cython.double,
    bw: cython.double,
    bx: cython.double,
    by: cython.double,
    bz: cython.double,
) -> tuple[cython.double, cython.double, cython.double, cython.double]:
    """The Hamilton product a ⊗ b of quaternions [w, x, y, z] (the rotation b, then a)."""
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


@cython.cfunc
@cython.inline
@cython.nogil
@cython.exceptval(check=False)
def quat_matrix(
    w: cython.double, x: cython.double, y: cython.double, z: cython.double
) -> tuple[
    cython.double,
    cython.double,
    cython.double,
    cython.double,
    cython.double,
    cython.double,
    cython.double,
    cython.double,
    cython.double,
]:
    """C_b^f of the unit quaternion [w, x, y, z] (``ins.attitude``'s convention), row by
    row: c00, c01, c02, c10, ..., c22."""
    return (
        1 - 2 * (y * y + z * z),
        2 * (x * y - w * z),
        2 * (x * z + w * y),
        2 * (x * y + w * z),
        1 - 2 * (x * x + z * z),
        2 * (y * z - w * x),
        2 * (x * z - w * y),
        2 * (y * z + w * x),
        1 - 2 * (x * x + y * y),
    )


def quat_products(
    a: cython.const[cython.double][:, :],
    b: cython.const[cython.double][:, :],
    out: cython.double[:, :],
) -> cython.int:
    """``quat_product`` of each row of ``a`` and ``b`` (n, 4), into ``out`` (n, 4)."""
    n = a.shape[0]
    if a.shape[1] < 4 or b.shape[0] != n or b.shape[1] < 4 or out.shape[0] != n or out.shape[1] < 4:
        raise ValueError("quat_products: a, b and out (n, 4) expected")
    for i in range(n):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = quat_product(
            a[i, 0], a[i, 1], a[i, 2], a[i, 3], b[i, 0], b[i, 1], b[i, 2], b[i, 3]
        )
    return 0


def quat_matrices(q: cython.const[cython.double][:, :], out: cython.double[:, :, :]) -> cython.int:
    """``quat_matrix`` of each row of ``q`` (n, 4), into ``out`` (n, 3, 3)."""
    n = q.shape[0]
    if q.shape[1] < 4 or out.shape[0] != n or out.shape[1] < 3 or out.shape[2] < 3:
        raise ValueError("quat_matrices: q (n, 4) and out (n, 3, 3) expected")
    for i in range(n):
        (
            out[i, 0, 0],
            out[i, 0, 1],
            out[i, 0, 2],
            out[i, 1, 0],
            out[i, 1, 1],
            out[i, 1, 2],
            out[i, 2, 0],
            out[i, 2, 1],
            out[i, 2, 2],
        ) = quat_matrix(q[i, 0], q[i, 1], q[i, 2], q[i, 3])
    return 0


@cython.cfunc
@cython.inline
def _write(
    out: cython.double[:, ::1],
    i: cython.Py_ssize_t,
    t: cython.double,
    s: cython.double[::1],
    samples: cython.double[:, ::1],
    accepted: cython.double,
) -> cython.int:
    j: cython.Py_ssize_t
    out[i, O_T] = t
    out[i, O_OK] = accepted
    for j in range(SAMPLE_COLS):
        out[i, O_RAW0 + j] = samples[i, j]
    for j in range(3):
        out[i, O_R0 + j] = s[R0 + j]
        out[i, O_V0 + j] = s[V0 + j]
    for j in range(4):
        out[i, O_Q0 + j] = s[Q0 + j]
    return 0


def integrate(
    state: cython.double[::1],
    params: cython.double[::1],
    bias: cython.double[::1],
    samples: cython.double[:, ::1],
    out: cython.double[:, ::1],
    flags: cython.uchar[::1],
    max_gap: cython.double,
) -> cython.int:
    """Integrate ``samples`` (n, 7: t, f body m/s^2, w body rad/s) from ``state``.

    ``params`` is ``Earth.params()``: Ω, |g0|, the gravity gradient.
    ``bias`` holds the accelerometer and gyro biases to subtract (``ins.state`` BA, BG).
    Writes one row of ``out`` (t, r, v, q, accepted, raw sample: OUT_COLS) and one
    ``flags`` byte per sample.
    Returns the number of samples flagged.
    """
    # the locals are C doubles when compiled
    cython.declare(
        ox=cython.double,
        oy=cython.double,
        oz=cython.double,
        g0=cython.double,
        t=cython.double,
        fx=cython.double,
        fy=cython.double,
        fz=cython.double,
        wx=cython.double,
        wy=cython.double,
        wz=cython.double,
        dt=cython.double,
        px=cython.double,
        py=cython.double,
        pz=cython.double,
        qx0=cython.double,
        qy0=cython.double,
        qz0=cython.double,
        d2=cython.double,
        tx=cython.double,
        ty=cython.double,
        tz=cython.double,
        a2=cython.double,
        cb=cython.double,
        sb=cython.double,
        a=cython.double,
        bw=cython.double,
        bx=cython.double,
        by=cython.double,
        bz=cython.double,
        ex=cython.double,
        ey=cython.double,
        ez=cython.double,
        e2=cython.double,
        ce=cython.double,
        se=cython.double,
        ew=cython.double,
        q0w=cython.double,
        q0x=cython.double,
        q0y=cython.double,
        q0z=cython.double,
        mw=cython.double,
        mx=cython.double,
        my=cython.double,
        mz=cython.double,
        nw=cython.double,
        nx=cython.double,
        ny=cython.double,
        nz=cython.double,
        inv=cython.double,
        c00=cython.double,
        c01=cython.double,
        c02=cython.double,
        c10=cython.double,
        c11=cython.double,
        c12=cython.double,
        c20=cython.double,
        c21=cython.double,
        c22=cython.double,
        f0x=cython.double,
        f0y=cython.double,
        f0z=cython.double,
        f1x=cython.double,
        f1y=cython.double,
        f1z=cython.double,
        dvx=cython.double,
        dvy=cython.double,
        dvz=cython.double,
        vx=cython.double,
        vy=cython.double,
        vz=cython.double,
        rx=cython.double,
        ry=cython.double,
        rz=cython.double,
        gx=cython.double,
        gy=cython.double,
        gz=cython.double,
        ax=cython.double,
        ay=cython.double,
        az=cython.double,
        pvx=cython.double,
        pvy=cython.double,
        pvz=cython.double,
        mvx=cython.double,
        mvy=cython.double,
        mvz=cython.double,
        mrx=cython.double,
        mry=cython.double,
        mrz=cython.double,
        nvx=cython.double,
        nvy=cython.double,
        nvz=cython.double,
    )
    ox, oy, oz = params[E_OMEGA0], params[E_OMEGA0 + 1], params[E_OMEGA0 + 2]
    g0 = params[E_GAMMA]
    G: cython.double[::1] = params[E_GRAD0 : E_GRAD0 + 9]
    nflag: cython.int = 0
    fl: cython.int
    for i in range(samples.shape[0]):
        t = samples[i, ST]
        fx = samples[i, SF0] - bias[BA0]
        fy = samples[i, SF0 + 1] - bias[BA0 + 1]
        fz = samples[i, SF0 + 2] - bias[BA0 + 2]
        wx = samples[i, SW0] - bias[BG0]
        wy = samples[i, SW0 + 1] - bias[BG0 + 1]
        wz = samples[i, SW0 + 2] - bias[BG0 + 2]
        fl = 0
        if not (
            isfinite(t)
            and isfinite(fx)
            and isfinite(fy)
            and isfinite(fz)
            and isfinite(wx)
            and isfinite(wy)
            and isfinite(wz)
        ):
            fl = _REJECTED
        elif t <= state[T]:
            fl = _BACKWARDS
        if fl != 0:
            flags[i] = fl
            nflag += 1
            _write(out, i, state[T], state, samples, 0.0)
            continue
        if state[PRIMED] == 0.0:
            # first sample of a segment: nothing to integrate yet
            state[T] = t
            state[F0], state[F0 + 1], state[F0 + 2] = fx, fy, fz
            state[W0], state[W0 + 1], state[W0 + 2] = wx, wy, wz
            state[PRIMED] = 1.0
            flags[i] = 0
            _write(out, i, t, state, samples, 1.0)
            continue
        dt = t - state[T]
        if dt > max_gap:
            fl = _GAP
            nflag += 1
        flags[i] = fl
        px, py, pz = state[F0], state[F0 + 1], state[F0 + 2]
        qx0, qy0, qz0 = state[W0], state[W0 + 1], state[W0 + 2]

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
            a = sqrt(a2)
            cb = cos(0.5 * a)
            sb = sin(0.5 * a) / a
        bw, bx, by, bz = cb, sb * tx, sb * ty, sb * tz
        # Earth-frame rotation: exp(-Ω dt)
        ex, ey, ez = -ox * dt, -oy * dt, -oz * dt
        e2 = ex * ex + ey * ey + ez * ez
        ce = 1.0 - e2 / 8.0
        se = 0.5 - e2 / 48.0
        ew, ex, ey, ez = ce, se * ex, se * ey, se * ez

        q0w, q0x, q0y, q0z = state[Q0], state[Q0 + 1], state[Q0 + 2], state[Q0 + 3]
        # m = q_old ⊗ b, then q = e ⊗ m
        mw, mx, my, mz = quat_product(q0w, q0x, q0y, q0z, bw, bx, by, bz)
        nw, nx, ny, nz = quat_product(ew, ex, ey, ez, mw, mx, my, mz)
        inv = 1.0 / sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        nw *= inv
        nx *= inv
        ny *= inv
        nz *= inv

        # --- specific force in the fixed frame at both ends
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_matrix(q0w, q0x, q0y, q0z)
        f0x = c00 * px + c01 * py + c02 * pz
        f0y = c10 * px + c11 * py + c12 * pz
        f0z = c20 * px + c21 * py + c22 * pz
        c00, c01, c02, c10, c11, c12, c20, c21, c22 = quat_matrix(nw, nx, ny, nz)
        f1x = c00 * fx + c01 * fy + c02 * fz
        f1y = c10 * fx + c11 * fy + c12 * fz
        f1z = c20 * fx + c21 * fy + c22 * fz
        dvx = 0.5 * (f0x + f1x) * dt
        dvy = 0.5 * (f0y + f1y) * dt
        dvz = 0.5 * (f0z + f1z) * dt

        vx, vy, vz = state[V0], state[V0 + 1], state[V0 + 2]
        rx, ry, rz = state[R0], state[R0 + 1], state[R0 + 2]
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

        state[Q0], state[Q0 + 1], state[Q0 + 2], state[Q0 + 3] = nw, nx, ny, nz
        state[V0], state[V0 + 1], state[V0 + 2] = nvx, nvy, nvz
        state[R0] = rx + 0.5 * (vx + nvx) * dt
        state[R0 + 1] = ry + 0.5 * (vy + nvy) * dt
        state[R0 + 2] = rz + 0.5 * (vz + nvz) * dt
        state[T] = t
        state[F0], state[F0 + 1], state[F0 + 2] = fx, fy, fz
        state[W0], state[W0 + 1], state[W0 + 2] = wx, wy, wz
        _write(out, i, t, state, samples, 1.0)
    return nflag


def beyond(samples: cython.double[:, :], limits: cython.double[:]) -> cython.Py_ssize_t:
    """How many samples (n, 7) have a reading beyond ``limits`` (6,: |f| per
    accelerometer axis, m/s^2, |w| per gyro axis, rad/s); NaN is not beyond."""
    k: cython.Py_ssize_t = 0
    if limits.shape[0] < 6 or samples.shape[1] < SAMPLE_COLS:
        raise ValueError("beyond: samples (n, 7) and limits (6,) expected")
    for i in range(samples.shape[0]):
        for j in range(6):
            if fabs(samples[i, SF0 + j]) > limits[j]:
                k += 1
                break
    return k


def screen(
    samples: cython.double[:, :],
    t_last: cython.double,
    t_clean: cython.double[:],
    ok: cython.uchar[:],
):
    """Screen a batch for rejected samples without integrating it.

    Writes ``ok[i]`` (1 if the sample is finite and later than every earlier accepted
    one, else 0; a uint8 or bool array's uint8 view) and
    ``t_clean[i]``, a non-decreasing time for locating marks (the last accepted
    time where a sample is rejected). Returns the last accepted time and the
    number of samples rejected.
    """
    nbad: cython.Py_ssize_t = 0
    good: cython.bint
    for i in range(samples.shape[0]):
        good = True
        for j in range(SAMPLE_COLS):
            if not isfinite(samples[i, j]):
                good = False
                break
        t = samples[i, ST]
        if good and t <= t_last:
            good = False
        if good:
            t_last = t
        else:
            nbad += 1
        ok[i] = good
        t_clean[i] = t_last
    return t_last, nbad
