"""The 18-state error-state Kalman filter beside the strap-down mechanization.

Error state (estimate minus truth), fixed frame unless noted:
  0:3   dr   position, m
  3:6   dv   velocity, m/s
  6:9   phi  attitude: C_est = (I + [phi x]) C_true, rad
  9:12  dba  accelerometer bias (body), m/s^2
  12:15 dbg  gyro bias (body), rad/s
  15:18 dk   the accelerometers' sensitivity to the body-x specific force (body):
             the x scale factor S_x and the misalignments M_yx, M_zx (the first
             column of the triad's residual scale/misalignment matrix)

Continuous error dynamics (f = C f_b the specific force, Omega the Earth rate,
G the gravity gradient):
  dr'  = dv
  dv'  = G dr - 2 Omega x dv - f x phi - C dba - C dk f_bx + C w_a
  phi' = -Omega x phi - C dbg + C w_g
  db'  = w_b   (a random walk with the bias instability's spectral density 2 s^2/tau:
               the turn-on bias is a constant, so the error must not decay)
  dk'  = 0     (calibration residuals: constants, prior from the sensor model)
with w_a, w_g the white noises of the sensor model's densities. Why dk: the trailer
moves along body x, so an error proportional to f_bx is invisible to a ZUPT on the
flat (it scales the along-track distance, S_x D, and crabs it sideways, M_yx R90 D)
and, left out, a grade changes it under the filter, which then reads it as a
heading error. With dk the stops on different grades and the turns observe it.

The mechanization runs per sample (``ins.strapdown.integrate``); the covariance is
propagated once per *epoch* of ``m`` accepted samples (10 at 500 Hz: 50 Hz) with
Phi = I + F dt + (F dt)^2 / 2 and Q = G Qc G^T dt. At an epoch whose samples were
all marked stationary, the filter takes
- ZUPT: the velocity is zero (sigma ``zupt_sigma``),
- ZARU: the epoch's mean bias-corrected rate equals the Earth rate in body axes
  (noise density^2 / dt, the white noise averaged over the epoch),
- a known point, when one is pending: the position equals its coordinates,
as scalar updates. At an epoch while moving (the marks say moving and the detector
found no stationary sample in it), with the non-holonomic constraint on
(``C_NHC`` > 0), a wheeled trailer neither slides sideways nor leaves the road:
- NHC: the body-frame lateral (y) and vertical (z) velocities are zero. The
  predicted body velocity is C^T v; with C_est = (I + [phi x]) C and
  v_est = v + dv, to first order
      C_est^T v_est - C^T v = C^T dv + C^T [v x] phi,
  so row j (1: y, 2: z) is H = [0, c_j^T, (c_j x v)^T, 0, 0] with c_j the j-th
  column of C (body axis j in the fixed frame), and z = (C_est^T v_est)_j.
  Its noise (``C_NHC``, ``NavConfig.nhc_sigma``, 0.05 m/s by default) is an
  assumption, not a sensor figure: taken as white at the epoch rate (50 Hz) it is a
  spectral density sigma^2 dt = 5e-5 (m/s)^2 s, which equals 2 s^2 tau of a lateral
  slip and sway of 1 cm/s rms correlated over 0.25 s (tyre scrub, frame and mount
  sway on asphalt at walking pace). A constant yaw boresight of the IMU on the
  trailer is not noise: it reads as v sin(delta) (2.4 cm/s per degree at 1.4 m/s)
  and must be calibrated out. The simulator's trailer follows its path exactly
  and its vibration is not kinematic, so it favours the constraint.
  Within a segment the constraint ties the attitude to the velocity direction; it
  cannot observe a heading error the velocity shares (a rotated segment), only the
  velocity error a tilt or a heading drift since the segment's ramps causes.
At either kind of epoch the filter then feeds the estimate back (closed loop) and
zeroes it. Each
epoch's transition inputs (``TRC``), updated covariance (upper triangle, ``NP``) and
applied correction are recorded for the Rauch-Tung-Striebel smoother
(``ins.smoother``), which rebuilds Phi, Q and the predicted covariance from them:
1.6 kB an epoch where Phi, Q and P kept whole take 5.4 kB.

All operations run in the same order whatever the batch split.
"""

from __future__ import annotations

import math

import numpy as np

from . import strapdown
from .jit import kernel

NX = 18
# accumulator slots (float64[ACC_SIZE])
A_COUNT, A_TPREV, A_W, A_F, A_STAT, A_EPOCH, A_NSTAY, A_KNOWN, A_KR, A_KS = (
    0, 1, 2, 5, 8, 9, 10, 11, 12, 15
)  # fmt: skip
A_SETTLE = 18  # stop after the epoch where the stay's stationary updates reach this count
A_HELD = 19  # samples of the epoch whose attitude was held (at rest)
A_ANYSTAT = 20  # 1.0 once a sample of the epoch was stationary by the detector
ACC_SIZE = 21
# filter settings (float64[CFG_SIZE]); C_NHC: 1-sigma (m/s) of the non-holonomic
# constraint, 0.0 = off
C_M, C_ZUPT, C_GAMMA, C_WIN, C_SA, C_SG, C_NHC = 0, 1, 2, 3, 4, 5, 6
CFG_SIZE = 7
DET_MAX = 256  # largest detector window, samples
# per epoch the smoother keeps transition's inputs (TRC floats), from which it rebuilds
# Phi and Q, and the updated covariance's upper triangle (NP floats)
TRC = 28
NP = NX * (NX + 1) // 2


def new_acc() -> np.ndarray:
    a = np.zeros(ACC_SIZE)
    a[A_TPREV] = -np.inf
    a[A_STAT] = 1.0
    a[A_SETTLE] = -1.0
    return a


@kernel(cache=True, nogil=True)
def _dcm(q, c):
    w, x, y, z = q[0], q[1], q[2], q[3]
    c[0, 0] = 1 - 2 * (y * y + z * z)
    c[0, 1] = 2 * (x * y - w * z)
    c[0, 2] = 2 * (x * z + w * y)
    c[1, 0] = 2 * (x * y + w * z)
    c[1, 1] = 1 - 2 * (x * x + z * z)
    c[1, 2] = 2 * (y * z - w * x)
    c[2, 0] = 2 * (x * z - w * y)
    c[2, 1] = 2 * (y * z + w * x)
    c[2, 2] = 1 - 2 * (x * x + y * y)


# The plain twins (``ins.jit``): numpy for the plain mode, equal to the kernels to
# rounding. Only where the loops would cost the 500 Hz path in Python: the matrix
# products and updates, and the detector's window.
def _np_mm(a, b, out):
    np.matmul(a, b, out=out)


@kernel(cache=True, nogil=True, plain=_np_mm)
def _mm(a, b, out):
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += a[i, k] * b[k, j]
            out[i, j] = s


def _np_mmt(a, b, out):
    np.matmul(a, b.T, out=out)


@kernel(cache=True, nogil=True, plain=_np_mmt)
def _mmt(a, b, out):
    """out = a b^T"""
    n = a.shape[0]
    for i in range(n):
        for j in range(n):
            s = 0.0
            for k in range(n):
                s += a[i, k] * b[j, k]
            out[i, j] = s


def _flat(r0, c0):
    return [(r0 + i) * NX + c0 + j for i in range(3) for j in range(3)]


# F's nonzero 3x3 blocks, in the order _np_transition fills them
_F_IDX = np.array(
    [k * NX + 3 + k for k in range(3)] + _flat(3, 0) + _flat(3, 3) + _flat(3, 6)
    + _flat(3, 9) + _flat(3, 15) + _flat(6, 6) + _flat(6, 12)
)  # fmt: skip
_DIAG = np.arange(NX) * (NX + 1)
_ONE3 = np.ones(3)


def transitions(tr, noise):
    """Phi and Q (K, NX, NX) of K epochs at once from their ``record_transition``
    inputs ``tr`` (K, TRC), in numpy: the plain twin of ``transition``, stacked (the
    plain RTS rebuilds a block of epochs with it)."""
    k = tr.shape[0]
    cf, f, fbx, dt, mfrac = tr[:, 0:9], tr[:, 9:12], tr[:, 12], tr[:, 13], tr[:, 14]
    p = tr[:, 15:28]
    z = np.zeros(k)
    w = np.stack((z, -p[:, 2], p[:, 1], p[:, 2], z, -p[:, 0], -p[:, 1], p[:, 0], z), axis=1)
    fx = np.stack((z, f[:, 2], -f[:, 1], -f[:, 2], z, f[:, 0], f[:, 1], -f[:, 0], z), axis=1)
    vals = np.concatenate(
        (np.ones((k, 3)), p[:, 4:13], -2.0 * w, fx, -cf, -cf * fbx[:, None], -w,
         -cf * mfrac[:, None]), axis=1,
    ) * dt[:, None]  # fmt: skip
    F = np.zeros((k, NX * NX))
    F[:, _F_IDX] = vals
    F = F.reshape(k, NX, NX)
    phi = F @ F
    phi *= 0.5
    phi += F
    phi.reshape(k, -1)[:, _DIAG] += 1.0
    c = cf.reshape(k, 3, 3)
    ct = c.transpose(0, 2, 1)
    qd = np.zeros((k, NX, NX))
    qd[:, 3:6, 3:6] = (c * noise[0:3]) @ ct * dt[:, None, None]
    qd[:, 6:9, 6:9] = (c * noise[3:6]) @ ct * dt[:, None, None] * mfrac[:, None, None]
    qd.reshape(k, -1)[:, _DIAG[9:15]] = noise[6:12] * dt[:, None]
    return phi, qd


def _np_transition(c, f, params, noise, dt, mfrac, phi, qd, fbx=0.0):
    # one epoch, on the 500 Hz path: three times faster than ``transitions`` of one
    ox, oy, oz = params[0], params[1], params[2]
    w = np.array([0.0, -oz, oy, oz, 0.0, -ox, -oy, ox, 0.0])
    fx = np.array([0.0, f[2], -f[1], -f[2], 0.0, f[0], f[1], -f[0], 0.0])
    cf = c.ravel()
    F = np.zeros((NX, NX))
    F.flat[_F_IDX] = np.concatenate(
        (_ONE3, params[4:13], -2.0 * w, fx, -cf, -cf * fbx, -w, -cf * mfrac)
    ) * dt
    np.matmul(F, F, out=phi)
    phi *= 0.5
    phi += F
    phi.flat[_DIAG] += 1.0
    qd[:] = 0.0
    qd[3:6, 3:6] = (c * noise[0:3]) @ c.T * dt
    qd[6:9, 6:9] = (c * noise[3:6]) @ c.T * dt * mfrac
    qd.flat[_DIAG[9:15]] = noise[6:12] * dt


@kernel(cache=True, nogil=True, plain=_np_transition)
def transition(c, f, params, noise, dt, mfrac, phi, qd, fbx=0.0):
    """Phi and Q (NX x NX) of one epoch of length ``dt`` with attitude ``c`` (C_b^f),
    mean fixed-frame specific force ``f`` and mean body-x specific force ``fbx``;
    ``mfrac`` is the fraction of the epoch whose attitude was integrated from the gyros
    (not held at rest). Anything new it reads must be recorded by
    ``record_transition`` too."""
    ox, oy, oz = params[0], params[1], params[2]
    F = np.zeros((NX, NX))
    for i in range(3):
        F[i, 3 + i] = 1.0
        for j in range(3):
            F[3 + i, j] = params[4 + 3 * i + j]
            F[3 + i, 9 + j] = -c[i, j]
            F[6 + i, 12 + j] = -c[i, j] * mfrac
            # the accelerometers' sensitivity to the body-x specific force (scale S_x,
            # crab M_yx, M_zx): delta f_b = k f_bx
            F[3 + i, 15 + j] = -c[i, j] * fbx
    # -2 Omega x (velocity), -Omega x (attitude)
    W = np.array([[0.0, -oz, oy], [oz, 0.0, -ox], [-oy, ox, 0.0]])
    for i in range(3):
        for j in range(3):
            F[3 + i, 3 + j] = -2.0 * W[i, j]
            F[6 + i, 6 + j] = -W[i, j]
    # -f x phi = [phi]... : -[f x] phi
    F[3, 7], F[3, 8] = f[2], -f[1]
    F[4, 6], F[4, 8] = -f[2], f[0]
    F[5, 6], F[5, 7] = f[1], -f[0]
    for i in range(NX):
        for j in range(NX):
            F[i, j] *= dt
    F2 = np.empty((NX, NX))
    _mm(F, F, F2)
    for i in range(NX):
        for j in range(NX):
            phi[i, j] = F[i, j] + 0.5 * F2[i, j]
        phi[i, i] += 1.0
    for i in range(NX):
        for j in range(NX):
            qd[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            sa = 0.0
            sg = 0.0
            for k in range(3):
                sa += c[i, k] * noise[k] * c[j, k]
                sg += c[i, k] * noise[3 + k] * c[j, k]
            qd[3 + i, 3 + j] = sa * dt
            qd[6 + i, 6 + j] = sg * dt * mfrac
        qd[9 + i, 9 + i] = noise[6 + i] * dt
        qd[12 + i, 12 + i] = noise[9 + i] * dt


@kernel(cache=True, nogil=True)
def record_transition(c, f, params, dt, mfrac, fbx, tr):
    """What ``transition`` was given, into ``tr`` (TRC): c (9, row-major), f (3),
    fbx, dt, mfrac, params (13), so that the smoother rebuilds Phi and Q exactly."""
    for i in range(3):
        for j in range(3):
            tr[3 * i + j] = c[i, j]
        tr[9 + i] = f[i]
    tr[12], tr[13], tr[14] = fbx, dt, mfrac
    for i in range(13):
        tr[15 + i] = params[i]


@kernel(cache=True, nogil=True)
def rebuild_transition(tr, noise, phi, qd):
    """Phi and Q from ``record_transition``'s ``tr``: the filter's, bit for bit."""
    c = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            c[i, j] = tr[3 * i + j]
    transition(c, tr[9:12], tr[15:28], noise, tr[13], tr[14], phi, qd, tr[12])


_IU = np.triu_indices(NX)


def _np_pack_sym(a, p):
    p[:] = a[_IU]


@kernel(cache=True, nogil=True, plain=_np_pack_sym)
def pack_sym(a, p):
    """The upper triangle of symmetric ``a`` (NX x NX) into ``p`` (NP), row by row."""
    n = a.shape[0]
    k = 0
    for i in range(n):
        for j in range(i, n):
            p[k] = a[i, j]
            k += 1


def _np_unpack_sym(p, a):
    a[_IU] = p
    a[_IU[1], _IU[0]] = p


@kernel(cache=True, nogil=True, plain=_np_unpack_sym)
def unpack_sym(p, a):
    """``a`` (NX x NX) from ``pack_sym``'s ``p``: bit for bit."""
    n = a.shape[0]
    k = 0
    for i in range(n):
        for j in range(i, n):
            a[i, j] = p[k]
            a[j, i] = p[k]
            k += 1


def _np_propagate(P, phi, qd, tmp):
    np.matmul(phi, P, out=tmp)
    np.matmul(tmp, phi.T, out=P)
    P[:] = 0.5 * (P + P.T) + qd


@kernel(cache=True, nogil=True, plain=_np_propagate)
def propagate(P, phi, qd, tmp):
    """P <- Phi P Phi^T + Q (in place)."""
    _mm(phi, P, tmp)
    _mmt(tmp, phi, P)
    for i in range(NX):
        for j in range(i, NX):
            v = 0.5 * (P[i, j] + P[j, i]) + qd[i, j]
            P[i, j] = v
            P[j, i] = v


def _np_row_update(P, x, h, z, r):
    ph = P @ h
    s = r + h @ ph
    if not s > 0.0:
        return
    k = ph / s
    x += k * (z - h @ x)
    P -= np.outer(k, ph)
    P[:] = 0.5 * (P + P.T)


def _np_scalar_update(P, x, j, sign, z, r):
    # a row update with a unit row: the same numbers
    h = np.zeros(NX)
    h[j] = sign
    _np_row_update(P, x, h, z, r)


@kernel(cache=True, nogil=True, plain=_np_scalar_update)
def scalar_update(P, x, j, sign, z, r):
    """Measurement z = sign * x[j] + noise(var r): update x and P in place."""
    s = P[j, j] + r
    if not s > 0.0:
        return
    innov = z - sign * x[j]
    k = np.empty(NX)
    for i in range(NX):
        k[i] = sign * P[i, j] / s
    row = np.empty(NX)
    for i in range(NX):
        row[i] = sign * P[j, i]
    for i in range(NX):
        x[i] += k[i] * innov
        for m in range(NX):
            P[i, m] -= k[i] * row[m]
    for i in range(NX):
        for m in range(i + 1, NX):
            v = 0.5 * (P[i, m] + P[m, i])
            P[i, m] = v
            P[m, i] = v


@kernel(cache=True, nogil=True, plain=_np_row_update)
def row_update(P, x, h, z, r):
    """Measurement z = h . x + noise(var r) for a general row ``h`` (NX): update x
    and P in place."""
    ph = np.empty(NX)
    for i in range(NX):
        s = 0.0
        for m in range(NX):
            s += P[i, m] * h[m]
        ph[i] = s
    s = r
    innov = z
    for i in range(NX):
        s += h[i] * ph[i]
        innov -= h[i] * x[i]
    if not s > 0.0:
        return
    for i in range(NX):
        k = ph[i] / s
        x[i] += k * innov
        for m in range(i, NX):
            v = P[i, m] - k * ph[m]
            P[i, m] = v
            P[m, i] = v


@kernel(cache=True, nogil=True)
def nhc_row(c, v, j, h):
    """Row ``h`` (NX) of the non-holonomic constraint on body axis ``j`` (1: y,
    2: z) for the nominal attitude ``c`` (C_b^f) and velocity ``v`` (fixed frame);
    returns the measurement z = (C^T v)_j (the truth is 0). See the module docstring."""
    for i in range(NX):
        h[i] = 0.0
    cx, cy, cz = c[0, j], c[1, j], c[2, j]
    h[3], h[4], h[5] = cx, cy, cz
    # c_j x v
    h[6] = cy * v[2] - cz * v[1]
    h[7] = cz * v[0] - cx * v[2]
    h[8] = cx * v[1] - cy * v[0]
    return cx * v[0] + cy * v[1] + cz * v[2]


@kernel(cache=True, nogil=True)
def nhc_update(P, x, c, v, r):
    """Non-holonomic constraint: body-frame lateral and vertical velocity zero
    (noise var ``r``), two scalar updates."""
    h = np.empty(NX)
    for j in (1, 2):
        z = nhc_row(c, v, j, h)
        row_update(P, x, h, z, r)


@kernel(cache=True, nogil=True)
def apply_correction(state, bias, kx, x):
    """Feed the error estimate x back into the mechanization state and biases."""
    fx_prev = state[11]
    for i in range(3):
        kx[i] -= x[15 + i]
        state[7 + i] -= x[i]
        state[4 + i] -= x[3 + i]
        bias[i] -= x[9 + i]
        bias[3 + i] -= x[12 + i]
        # the held previous sample was corrected with the old bias and sensitivity
        state[11 + i] += x[9 + i] + x[15 + i] * fx_prev
        state[14 + i] += x[12 + i]
    # q_true = exp(-phi/2) (x) q_est
    hw, hx, hy, hz = 1.0, -0.5 * x[6], -0.5 * x[7], -0.5 * x[8]
    qw, qx, qy, qz = state[0], state[1], state[2], state[3]
    nw = hw * qw - hx * qx - hy * qy - hz * qz
    nx = hw * qx + hx * qw + hy * qz - hz * qy
    ny = hw * qy - hx * qz + hy * qw + hz * qx
    nz = hw * qz + hx * qy - hy * qx + hz * qw
    inv = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    state[0], state[1], state[2], state[3] = nw * inv, nx * inv, ny * inv, nz * inv


def window_stats(x, win, sa, sg):
    """``window_stat`` of every full window of the rows ``x`` (m, 6) at once, in numpy
    (the plain kernels' detector): (m - win + 1,), inf for a window holding a
    non-finite value. From running sums of the deviations from the first row (near
    the windows' means: no cancellation against gravity's 9.8 m/s^2)."""
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        x = np.where(bad[:, None], 0.0, x)
    d = np.concatenate((np.zeros((1, 6)), x - x[0]))
    s1 = np.cumsum(d, axis=0)
    s2 = np.cumsum(d * d, axis=0)
    a1 = s1[win:] - s1[:-win]
    ss = (s2[win:] - s2[:-win]) - a1 * a1 / win
    st = (ss[:, 0:3].sum(axis=1) / (sa * sa) + ss[:, 3:6].sum(axis=1) / (sg * sg)) / (win - 1)
    if bad.any():
        nb = np.concatenate(([0], np.cumsum(bad)))
        st[nb[win:] - nb[:-win] > 0] = np.inf
    return st


@kernel(cache=True, nogil=True)
def window_stat(buf, nfill, win, sa, sg):
    """Stationarity statistic of the last ``win`` raw samples in the ring ``buf``
    (DET_MAX, 6): mean over the window of the squared deviations from the window
    mean, accelerometers over sa^2 and gyros over sg^2 (about 6 at rest)."""
    n = min(nfill, win)
    if n < 2:
        return 0.0
    total = 0.0
    for ch in range(6):
        m = 0.0
        for k in range(n):
            m += buf[(nfill - 1 - k) % DET_MAX, ch]
        m /= n
        s = 0.0
        for k in range(n):
            d = buf[(nfill - 1 - k) % DET_MAX, ch] - m
            s += d * d
        total += s / (sa * sa if ch < 3 else sg * sg)
    return total / (n - 1)


@kernel(cache=True, nogil=True)
def close_epoch(state, params, bias, kx, P, acc, noise, t, phase_ok, rz, rn, tr, pf, dx):
    """Close the epoch the accumulator ``acc`` holds, ending at sample time ``t``:
    propagate P, take the epoch's updates (ZUPT, ZARU, known point at rest; NHC
    rolling), feed the correction back, record it (``tr``, ``pf``, ``dx``) and reset
    the accumulator. Returns the update kind (0 none or NHC, 1 at rest, 2 with a
    known point)."""
    c = np.empty((3, 3))
    phi = np.empty((NX, NX))
    qd = np.empty((NX, NX))
    tmp = np.empty((NX, NX))
    x = np.zeros(NX)
    dt = t - acc[A_TPREV]
    cnt = acc[A_COUNT]
    _dcm(state[0:4], c)
    fb = np.empty(3)
    wb = np.empty(3)
    for k in range(3):
        fb[k] = acc[A_F + k] / cnt
        wb[k] = acc[A_W + k] / cnt
    f = np.zeros(3)
    for r in range(3):
        for k in range(3):
            f[r] += c[r, k] * fb[k]
    mfrac = 1.0 - acc[A_HELD] / cnt
    transition(c, f, params, noise, dt, mfrac, phi, qd, fb[0])
    record_transition(c, f, params, dt, mfrac, fb[0], tr)
    propagate(P, phi, qd, tmp)
    upd = 0.0
    if acc[A_STAT] > 0.5:
        upd = 1.0
        for k in range(3):
            scalar_update(P, x, 3 + k, 1.0, state[4 + k], rz)
        # ZARU: mean corrected rate minus the Earth rate in body axes = -dbg
        for k in range(3):
            e_b = c[0, k] * params[0] + c[1, k] * params[1] + c[2, k] * params[2]
            scalar_update(P, x, 12 + k, -1.0, wb[k] - e_b, noise[3 + k] / dt)
        if acc[A_KNOWN] > 0.5:
            for k in range(3):
                scalar_update(P, x, k, 1.0, state[7 + k] - acc[A_KR + k], acc[A_KS + k])
            acc[A_KNOWN] = 0.0
            upd = 2.0
        apply_correction(state, bias, kx, x)
        acc[A_NSTAY] += 1.0
    elif rn > 0.0 and not phase_ok and acc[A_ANYSTAT] < 0.5:
        v = np.empty(3)
        for k in range(3):
            v[k] = state[4 + k]
        nhc_update(P, x, c, v, rn)
        apply_correction(state, bias, kx, x)
    pack_sym(P, pf)
    for k in range(NX):
        dx[k] = x[k]
    acc[A_EPOCH] += 1.0
    acc[A_COUNT] = 0.0
    acc[A_TPREV] = t
    acc[A_STAT] = 1.0
    acc[A_HELD] = 0.0
    acc[A_ANYSTAT] = 0.0
    for k in range(6):
        acc[A_W + k] = 0.0
    return upd


def _np_run(state, params, bias, kx, P, acc, noise, cfg, det, det_n, samples, phase_ok,
            out, flags, sig, stat, epoch_id, max_gap,
            rec_tr, rec_pf, rec_dx, rec_t, rec_upd):  # fmt: skip
    """The plain twin of ``run``: the same steps, an epoch's samples at a time (the
    detector's windows, the corrections and the sums in numpy; the strap-down kernel
    called once per run of samples held or not). A held run's Earth rate takes the
    attitude at the run's start, which holding keeps to rounding."""
    n = samples.shape[0]
    if n == 0:
        return 0, 0, 0
    m, win, gamma = int(cfg[C_M]), int(cfg[C_WIN]), cfg[C_GAMMA]
    rz = cfg[C_ZUPT] * cfg[C_ZUPT]
    rn = cfg[C_NHC] * cfg[C_NHC]
    t = samples[:, 0]
    # what the strap-down kernel accepts (finite, after the last accepted time) is what
    # the detector takes; the common case, all of them, is checked first
    if np.isfinite(samples).all() and t[0] > state[10] and (n == 1 or (t[1:] > t[:-1]).all()):
        ok = np.ones(n, dtype=bool)
        pushed = samples[:, 1:7]
    else:
        good = np.isfinite(samples).all(axis=1)
        prev = np.maximum.accumulate(
            np.concatenate(([state[10]], np.where(good, t, -np.inf)[:-1]))
        )
        ok = good & (t > prev)
        pushed = samples[ok, 1:7]
    n0 = int(det_n[0])
    h0 = min(n0, win - 1)
    kmin = win - 1 - h0  # the first pushed sample with a full window
    s_ok = np.zeros(n, dtype=bool)
    npu = pushed.shape[0]
    if npu > kmin:
        hist = det[(n0 - h0 + np.arange(h0)) % DET_MAX]
        st = window_stats(np.concatenate((hist, pushed)), win, cfg[C_SA], cfg[C_SG])
        sp = np.zeros(npu, dtype=bool)
        sp[kmin:] = st < gamma
        s_ok[ok] = sp
    # held: stationary, the marks say at rest, and the integrator primed (by an earlier
    # accepted sample)
    if not phase_ok:
        hold = np.zeros(n, dtype=bool)
    elif state[17] != 0.0:
        hold = s_ok
    else:
        hold = s_ok & np.concatenate(([False], np.cumsum(ok)[:-1] > 0))
    counted = ok.copy()
    if acc[A_TPREV] == -np.inf and ok.any():
        first = int(np.argmax(ok))
        counted[first] = False  # the go sample: it starts the first epoch
        acc[A_TPREV] = t[first]
    ccum = np.cumsum(counted)
    rows = samples.copy()
    c = np.empty((3, 3))
    ne = nflag = i = 0
    while i < n:
        base = ccum[i - 1] if i > 0 else 0
        jc = int(np.searchsorted(ccum, base + (m - acc[A_COUNT])))
        closes = jc < n
        j = jc + 1 if closes else n
        r = rows[i:j]
        fx = samples[i:j, 1] - bias[0]
        r[:, 1:4] -= kx[None, :] * fx[:, None]
        h = hold[i:j]
        cuts = [i, *(i + 1 + np.flatnonzero(h[1:] != h[:-1])), j]
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            if hold[a]:
                _dcm(state[0:4], c)
                rows[a:b, 4:7] = bias[3:6] + (c[0] * params[0] + c[1] * params[1]
                                              + c[2] * params[2])  # fmt: skip
            nflag += strapdown.integrate(state, params, bias, rows[a:b], out[a:b], flags[a:b],
                                         max_gap)  # fmt: skip
        out[i:j, 13:19] = samples[i:j, 1:7]
        epoch_id[i:j] = acc[A_EPOCH] + 1.0
        sig[i:j, 0] = math.sqrt(max(P[0, 0] + P[1, 1], 0.0))
        sig[i:j, 1] = math.sqrt(max(P[2, 2], 0.0))
        stat[i:j] = s_ok[i:j] & ok[i:j]
        cm = counted[i:j]
        if cm.any():
            so = s_ok[i:j][cm]
            if not (so.all() and phase_ok):
                acc[A_STAT] = 0.0
            if so.any():
                acc[A_ANYSTAT] = 1.0
            acc[A_F : A_F + 3] += (r[cm, 1:4] - bias[0:3]).sum(axis=0)
            acc[A_W : A_W + 3] += (samples[i:j][cm, 4:7] - bias[3:6]).sum(axis=0)
            acc[A_COUNT] += float(cm.sum())
            acc[A_HELD] += float(h[cm].sum())
        i = j
        if closes:
            upd = close_epoch(state, params, bias, kx, P, acc, noise, t[j - 1], phase_ok, rz, rn,
                              rec_tr[ne], rec_pf[ne], rec_dx[ne])  # fmt: skip
            rec_t[ne] = t[j - 1]
            rec_upd[ne] = upd
            ne += 1
            if upd > 0.0 and acc[A_NSTAY] == acc[A_SETTLE]:
                break
    # the detector keeps what was consumed
    add = samples[:i][ok[:i], 1:7]
    k = add.shape[0]
    if k:
        keep = add[-DET_MAX:]
        det[(n0 + k - keep.shape[0] + np.arange(keep.shape[0])) % DET_MAX] = keep
        det_n[0] = n0 + k
    return i, ne, nflag


@kernel(cache=True, nogil=True, plain=_np_run)
def run(state, params, bias, kx, P, acc, noise, cfg, det, det_n, samples, phase_ok,
        out, flags, sig, stat, epoch_id, max_gap,
        rec_tr, rec_pf, rec_dx, rec_t, rec_upd):  # fmt: skip
    """Integrate ``samples`` (n, 7) and run the filter over them.

    ``phase_ok``: the marks say the platform is at rest (ZUPT/ZARU allowed where
    the detector agrees). Writes per sample the mechanization row ``out``, ``flags``,
    ``sig`` (sigma_h, sigma_v from the current covariance), ``stat`` (detector says
    stationary) and ``epoch_id`` (the epoch that closes the sample's interval).
    Records each closed epoch in the ``rec_*`` arrays.
    Returns (samples consumed, epochs recorded, samples flagged): it stops early
    right after the epoch at which the stay's stationary-update count reaches
    ``acc[A_SETTLE]``.
    """
    m = int(cfg[C_M])
    win = int(cfg[C_WIN])
    gamma = cfg[C_GAMMA]
    rz = cfg[C_ZUPT] * cfg[C_ZUPT]
    rn = cfg[C_NHC] * cfg[C_NHC]
    ne = 0
    nflag = 0
    c = np.empty((3, 3))
    row = np.empty((1, 7))
    n = samples.shape[0]
    i = 0
    while i < n:
        # detector on the raw sample (before integrating it: a sample at rest is
        # integrated with its attitude held)
        good = True
        for ch in range(7):
            if not math.isfinite(samples[i, ch]):
                good = False
        s_ok = False
        if good and samples[i, 0] > state[10]:
            slot = det_n[0] % DET_MAX
            for ch in range(6):
                det[slot, ch] = samples[i, 1 + ch]
            det_n[0] += 1
            s_ok = det_n[0] >= win and window_stat(det, det_n[0], win, cfg[C_SA], cfg[C_SG]) < gamma
        hold = s_ok and phase_ok and state[17] != 0.0
        # the specific force with the estimated body-x sensitivity taken out
        for ch in range(7):
            row[0, ch] = samples[i, ch]
        fx = samples[i, 1] - bias[0]
        for k in range(3):
            row[0, 1 + k] -= kx[k] * fx
        if hold:
            # at rest the true rate is the Earth rate: hold the attitude
            _dcm(state[0:4], c)
            for k in range(3):
                row[0, 4 + k] = bias[3 + k] + (
                    c[0, k] * params[0] + c[1, k] * params[1] + c[2, k] * params[2]
                )
        fl = strapdown.integrate(state, params, bias, row, out[i : i + 1], flags[i : i + 1],
                                 max_gap)  # fmt: skip
        for ch in range(6):
            out[i, 13 + ch] = samples[i, 1 + ch]
        nflag += fl
        epoch_id[i] = acc[A_EPOCH] + 1.0
        sig[i, 0] = math.sqrt(max(P[0, 0] + P[1, 1], 0.0))
        sig[i, 1] = math.sqrt(max(P[2, 2], 0.0))
        if flags[i] & (strapdown.FLAG_REJECTED | strapdown.FLAG_BACKWARDS):
            stat[i] = False
            i += 1
            continue
        stat[i] = s_ok
        t = samples[i, 0]
        if acc[A_TPREV] == -np.inf:
            acc[A_TPREV] = t  # the go sample: the start of the first epoch
            i += 1
            continue
        if not (s_ok and phase_ok):
            acc[A_STAT] = 0.0
        if s_ok:
            acc[A_ANYSTAT] = 1.0
        for k in range(3):
            acc[A_F + k] += row[0, 1 + k] - bias[k]
            acc[A_W + k] += samples[i, 4 + k] - bias[3 + k]
        acc[A_COUNT] += 1.0
        if hold:
            acc[A_HELD] += 1.0
        i += 1
        if acc[A_COUNT] < m:
            continue
        # ---------------------------------------------------------- epoch
        upd = close_epoch(state, params, bias, kx, P, acc, noise, t, phase_ok, rz, rn,
                          rec_tr[ne], rec_pf[ne], rec_dx[ne])  # fmt: skip
        rec_t[ne] = t
        rec_upd[ne] = upd
        ne += 1
        if upd > 0.0 and acc[A_NSTAY] == acc[A_SETTLE]:
            break
    return i, ne, nflag
