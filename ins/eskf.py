"""The 18-state error-state Kalman filter beside the strap-down mechanization (a
compiled module, see ``ins.kernels``).

Error state (estimate minus truth; slots named in ``ins.state``), fixed frame unless
noted: position DR, velocity DV, attitude PHI (C_est = (I + [phi x]) C_true),
accelerometer bias DBA and gyro bias DBG (body), and DK, the accelerometers'
sensitivity to the body-x specific force (body: the x scale factor S_x and the
misalignments M_yx, M_zx, the first column of the triad's residual
scale/misalignment matrix).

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

The mechanization runs per sample (``ins.strapdown.integrate``), the stationarity
detector too (``ins.detector.Detector``; a sample at rest by the marks and the
detector is integrated with its attitude held); the covariance is propagated once per *epoch* of
``m`` accepted samples (``NavConfig.epoch``, 0.02 s: 10 at 500 Hz) with Phi = I + F dt +
(F dt)^2 / 2 and Q = G Qc G^T dt (``transition``). At an epoch's close the filter asks
each of its measurements (``ins.measurements``: ``Zupt``, ``Zaru``, ``KnownPoint``,
``Nhc``, ``Gnss``, small pieces behind one interface) for the rows it has for this epoch, takes
them as scalar updates, feeds the estimate back (closed loop) and zeroes it. Each
epoch's transition inputs (``TRC`` floats), updated covariance (upper triangle, ``NP``)
and applied correction are recorded for the Rauch-Tung-Striebel smoother
(``ins.smoother``), which rebuilds Phi, Q and the predicted covariance from them with
the same ``transition``: 1.6 kB an epoch.

All operations run in the same order whatever the batch split.
"""

from __future__ import annotations

import numpy as np

from . import state as _s
from . import strapdown

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython

if cython.compiled:
    from cython.cimports.ins.detector import Detector
    from cython.cimports.ins.matrix import mm, pack_sym
    from cython.cimports.ins.measurements import EpochContext, Gnss, KnownPoint, Measurement
    from cython.cimports.ins.strapdown import integrate, quat_matrix, quat_product
    from cython.cimports.libc.math import INFINITY, fabs, isfinite, sqrt
else:
    from math import fabs, isfinite, sqrt
    from math import inf as INFINITY

    from .detector import Detector
    from .matrix import mm, pack_sym
    from .measurements import EpochContext, Gnss, KnownPoint, Measurement
    from .strapdown import integrate, quat_matrix, quat_product

NX = _s.NX
_NX = cython.declare(cython.Py_ssize_t, NX)
_Q0 = cython.declare(cython.Py_ssize_t, _s.Q0)
_V0 = cython.declare(cython.Py_ssize_t, _s.V0)
_R0 = cython.declare(cython.Py_ssize_t, _s.R0)
_T = cython.declare(cython.Py_ssize_t, _s.T)
_F0 = cython.declare(cython.Py_ssize_t, _s.F0)
_W0 = cython.declare(cython.Py_ssize_t, _s.W0)
_PRIMED = cython.declare(cython.Py_ssize_t, _s.PRIMED)
_DR0 = cython.declare(cython.Py_ssize_t, _s.DR0)
_DV0 = cython.declare(cython.Py_ssize_t, _s.DV0)
_PHI0 = cython.declare(cython.Py_ssize_t, _s.PHI0)
_DBA0 = cython.declare(cython.Py_ssize_t, _s.DBA0)
_DBG0 = cython.declare(cython.Py_ssize_t, _s.DBG0)
_DK0 = cython.declare(cython.Py_ssize_t, _s.DK0)
_RAW0 = cython.declare(cython.Py_ssize_t, _s.O_RAW0)
_ST = cython.declare(cython.Py_ssize_t, _s.ST)  # a sample's time column,
_SF0 = cython.declare(cython.Py_ssize_t, _s.SF0)  # specific force
_SW0 = cython.declare(cython.Py_ssize_t, _s.SW0)  # and angular rate
_SAMPLE_COLS = cython.declare(cython.Py_ssize_t, _s.SAMPLE_COLS)
_BA0 = cython.declare(cython.Py_ssize_t, _s.BA0)  # the accelerometer biases in bias
_BG0 = cython.declare(cython.Py_ssize_t, _s.BG0)  # and the gyro biases
_E_OMEGA0 = cython.declare(cython.Py_ssize_t, _s.E_OMEGA0)  # Earth.params(): the Earth rate
_E_GRAD0 = cython.declare(cython.Py_ssize_t, _s.E_GRAD0)  # and the gravity gradient
_EARTH_SIZE = cython.declare(cython.Py_ssize_t, _s.EARTH_SIZE)
_N_ACC0 = cython.declare(cython.Py_ssize_t, _s.N_ACC0)  # ImuSpec.vector(): the densities^2
_N_GYRO0 = cython.declare(cython.Py_ssize_t, _s.N_GYRO0)
_N_BA0 = cython.declare(cython.Py_ssize_t, _s.N_BA0)  # and the biases' random walks
_N_BG0 = cython.declare(cython.Py_ssize_t, _s.N_BG0)
_E_GAMMA = cython.declare(cython.Py_ssize_t, _s.E_GAMMA)  # normal gravity at the origin
_N_DYN0 = cython.declare(cython.Py_ssize_t, _s.N_DYN0)  # the dynamic error per body axis
_REJECTED = cython.declare(cython.int, strapdown.FLAG_REJECTED)
_BACKWARDS = cython.declare(cython.int, strapdown.FLAG_BACKWARDS)

# ---------------------------------------------------------------- the epoch's sums
# accumulator slots (float64[ACC_SIZE])
A_COUNT = 0  # accepted samples in the epoch
_A_COUNT = cython.declare(cython.Py_ssize_t, A_COUNT)
A_TPREV = 1  # the epoch's start, -inf before the first
_A_TPREV = cython.declare(cython.Py_ssize_t, A_TPREV)
A_W = 2  # (3) sum of the bias-corrected rates, rad/s
_A_W = cython.declare(cython.Py_ssize_t, A_W)
A_F = 5  # (3) sum of the corrected specific forces
_A_F = cython.declare(cython.Py_ssize_t, A_F)
A_STAT = 8  # 1.0 while every sample was at rest
_A_STAT = cython.declare(cython.Py_ssize_t, A_STAT)
A_EPOCH = 9  # epochs closed
_A_EPOCH = cython.declare(cython.Py_ssize_t, A_EPOCH)
A_NSTAY = 10  # epochs with updates at rest in this stay
_A_NSTAY = cython.declare(cython.Py_ssize_t, A_NSTAY)
A_SETTLE = 11  # return once A_NSTAY reaches it (-1: never)
_A_SETTLE = cython.declare(cython.Py_ssize_t, A_SETTLE)
A_HELD = 12  # samples whose attitude was held
_A_HELD = cython.declare(cython.Py_ssize_t, A_HELD)
A_ANYSTAT = 13  # 1.0 once a sample was at rest (detector)
_A_ANYSTAT = cython.declare(cython.Py_ssize_t, A_ANYSTAT)
A_SAT = 14  # samples in the epoch at the end of an accelerometer's range
_A_SAT = cython.declare(cython.Py_ssize_t, A_SAT)
A_F2 = 15  # (3) sum of the corrected specific forces' squares (the epoch's spread)
_A_F2 = cython.declare(cython.Py_ssize_t, A_F2)
ACC_SIZE = 18
# filter settings (float64[CFG_SIZE])
C_M = 0  # samples per epoch
_C_M = cython.declare(cython.Py_ssize_t, C_M)
C_GAMMA = 1  # detector threshold (these four: the filter's Detector is made of them)
C_WIN = 2  # detector window, samples
C_SA = 3  # per-sample accelerometer noise, m/s^2
C_SG = 4  # per-sample gyro noise, rad/s
_C_SA = cython.declare(cython.Py_ssize_t, C_SA)
C_TWIN = 5  # detector window, s
_C_TWIN = cython.declare(cython.Py_ssize_t, C_TWIN)
C_TURNS = 6  # 1.0: the detector tests the mean rate too (window_turn)
_C_TURNS = cython.declare(cython.Py_ssize_t, C_TURNS)
C_RANGE_A = 7  # the accelerometers' range, m/s^2 (a reading at its end is clipped)
_C_RANGE_A = cython.declare(cython.Py_ssize_t, C_RANGE_A)
C_DYN = 8  # the dynamic error's variance now, in units of ImuSpec.vector's (1: as given)
_C_DYN = cython.declare(cython.Py_ssize_t, C_DYN)
C_DYN_X = 9  # 1.0: the body-x column's residuals too (0.0: the DK states estimate them)
_C_DYN_X = cython.declare(cython.Py_ssize_t, C_DYN_X)
C_BREAK_GNSS = 10  # 1.0: ``run`` returns right after an epoch that took a GNSS fix
_C_BREAK_GNSS = cython.declare(cython.Py_ssize_t, C_BREAK_GNSS)
# (3 x 3, row-major) the gyros' scale-factor and misalignment residuals squared times the
# time their error stays correlated (s): the attitude's variance an epoch beyond the
# white noise is, per body axis i, dt sum_j C_GDYN[i, j] w_j^2 (zero: none, as without
# GNSS; the strategy sets them once fixes observe what a turn does to the heading)
C_GDYN0 = 11
_C_GDYN0 = cython.declare(cython.Py_ssize_t, C_GDYN0)
CFG_SIZE = 20
#: a reading within this fraction of its range's end is taken as clipped
CLIP = 0.99
_CLIP = cython.declare(cython.double, CLIP)
MAX_ROWS = 32  # measurement rows an epoch may take
_MAX_ROWS = cython.declare(cython.Py_ssize_t, MAX_ROWS)
# per epoch the smoother keeps transition's inputs (TRC floats: C_b^f row-major (9), the
# mean fixed-frame specific force (3), the mean body-x specific force, dt, the integrated
# fraction, Earth.params() (13)), from which it rebuilds Phi and Q, and the updated
# covariance's upper triangle (NP floats)
TR_C, TR_F, TR_FBX, TR_DT, TR_MFRAC, TR_PARAMS = 0, 9, 12, 13, 14, 15
TR_QV = TR_PARAMS + _s.EARTH_SIZE  # velocity variance beyond the white noise, (m/s)^2
TR_QA = TR_QV + 1  # (3) attitude variance per body axis beyond the white noise, rad^2
TRC = TR_QA + 3  # 32
# the same as C constants, for the loops that run without the GIL
_TR_C = cython.declare(cython.Py_ssize_t, TR_C)
_TR_F = cython.declare(cython.Py_ssize_t, TR_F)
_TR_FBX = cython.declare(cython.Py_ssize_t, TR_FBX)
_TR_DT = cython.declare(cython.Py_ssize_t, TR_DT)
_TR_MFRAC = cython.declare(cython.Py_ssize_t, TR_MFRAC)
_TR_PARAMS = cython.declare(cython.Py_ssize_t, TR_PARAMS)
_TR_QV = cython.declare(cython.Py_ssize_t, TR_QV)
_TR_QA = cython.declare(cython.Py_ssize_t, TR_QA)
_TRC = cython.declare(cython.Py_ssize_t, TRC)
NP = _s.NX * (_s.NX + 1) // 2
# an epoch's update kinds (recorded per epoch)
UPD_NONE, UPD_REST, UPD_KNOWN, UPD_GNSS = 0.0, 1.0, 2.0, 3.0
_UPD_GNSS = cython.declare(cython.double, UPD_GNSS)


def new_acc() -> np.ndarray:
    a = np.zeros(ACC_SIZE)
    a[A_TPREV] = -np.inf
    a[A_STAT] = 1.0
    a[A_SETTLE] = -1.0
    return a


# ---------------------------------------------------------------- the epoch's algebra
@cython.cfunc
def _dcm(q: cython.double[:], c: cython.double[:, :]) -> cython.int:
    """C_b^f from the quaternion q [w, x, y, z], into c (3 x 3)."""
    (c[0, 0], c[0, 1], c[0, 2], c[1, 0], c[1, 1], c[1, 2], c[2, 0], c[2, 1], c[2, 2]) = quat_matrix(
        q[0], q[1], q[2], q[3]
    )
    return 0


@cython.nogil
@cython.ccall
def transition(
    c: cython.double[:, :],
    f: cython.double[:],
    params: cython.double[:],
    noise: cython.double[:],
    dt: cython.double,
    mfrac: cython.double,
    fbx: cython.double,
    qv: cython.double,
    qa: cython.double[:],
    phi: cython.double[:, :],
    qd: cython.double[:, :],
    work: cython.double[:, :, ::1],
) -> cython.int:
    """Phi and Q (NX x NX) of one epoch of length ``dt`` with attitude ``c`` (C_b^f),
    mean fixed-frame specific force ``f`` and mean body-x specific force ``fbx``;
    ``mfrac`` is the fraction of the epoch whose attitude was integrated from the gyros
    (not held at rest); ``qv`` the velocity variance per axis beyond the sensors'
    white noise ((m/s)^2: ``dynamic_qv``'s, the calibration residuals in the
    manoeuvre and the clipped readings); ``qa`` (3) the attitude variance per body axis
    beyond the gyros' white noise (rad^2: their residuals in a turn, ``C_GDYN``).
    ``work`` (>= 2, NX, NX) is scratch. The smoother rebuilds an
    epoch's with it from what ``record_transition`` kept: anything new it reads must
    be recorded there too."""
    ox, oy, oz = params[_E_OMEGA0], params[_E_OMEGA0 + 1], params[_E_OMEGA0 + 2]
    sa: cython.double
    sg: cython.double
    Fv: cython.double[:, ::1] = work[0]
    F2v: cython.double[:, ::1] = work[1]
    for i in range(_NX):
        for j in range(_NX):
            Fv[i, j] = 0.0
    for i in range(3):
        Fv[_DR0 + i, _DV0 + i] = 1.0
        for j in range(3):
            Fv[_DV0 + i, _DR0 + j] = params[_E_GRAD0 + 3 * i + j]
            Fv[_DV0 + i, _DBA0 + j] = -c[i, j]
            Fv[_PHI0 + i, _DBG0 + j] = -c[i, j] * mfrac
            # the accelerometers' sensitivity to the body-x specific force (scale S_x,
            # crab M_yx, M_zx): delta f_b = k f_bx
            Fv[_DV0 + i, _DK0 + j] = -c[i, j] * fbx
    # -2 Omega x (velocity), -Omega x (attitude)
    # W = [Omega x] = [[0, -oz, oy], [oz, 0, -ox], [-oy, ox, 0]]
    Fv[_DV0, _DV0 + 1], Fv[_DV0, _DV0 + 2] = -2.0 * -oz, -2.0 * oy
    Fv[_DV0 + 1, _DV0], Fv[_DV0 + 1, _DV0 + 2] = -2.0 * oz, -2.0 * -ox
    Fv[_DV0 + 2, _DV0], Fv[_DV0 + 2, _DV0 + 1] = -2.0 * -oy, -2.0 * ox
    Fv[_PHI0, _PHI0 + 1], Fv[_PHI0, _PHI0 + 2] = oz, -oy
    Fv[_PHI0 + 1, _PHI0], Fv[_PHI0 + 1, _PHI0 + 2] = -oz, ox
    Fv[_PHI0 + 2, _PHI0], Fv[_PHI0 + 2, _PHI0 + 1] = oy, -ox
    # -f x phi
    Fv[_DV0, _PHI0 + 1], Fv[_DV0, _PHI0 + 2] = f[2], -f[1]
    Fv[_DV0 + 1, _PHI0], Fv[_DV0 + 1, _PHI0 + 2] = -f[2], f[0]
    Fv[_DV0 + 2, _PHI0], Fv[_DV0 + 2, _PHI0 + 1] = f[1], -f[0]
    for i in range(_NX):
        for j in range(_NX):
            Fv[i, j] *= dt
    mm(Fv, Fv, F2v)
    for i in range(_NX):
        for j in range(_NX):
            phi[i, j] = Fv[i, j] + 0.5 * F2v[i, j]
        phi[i, i] += 1.0
    for i in range(_NX):
        for j in range(_NX):
            qd[i, j] = 0.0
    for i in range(3):
        for j in range(3):
            sa = 0.0
            sg = 0.0
            for k in range(3):
                sa += c[i, k] * noise[_N_ACC0 + k] * c[j, k]
                sg += c[i, k] * noise[_N_GYRO0 + k] * c[j, k]
            qd[_DV0 + i, _DV0 + j] = sa * dt
            qd[_PHI0 + i, _PHI0 + j] = sg * dt * mfrac
        qd[_DV0 + i, _DV0 + i] += qv
        qd[_DBA0 + i, _DBA0 + i] = noise[_N_BA0 + i] * dt
        qd[_DBG0 + i, _DBG0 + i] = noise[_N_BG0 + i] * dt
    if qa[0] != 0.0 or qa[1] != 0.0 or qa[2] != 0.0:
        for i in range(3):
            for j in range(3):
                sg = 0.0
                for k in range(3):
                    sg += c[i, k] * qa[k] * c[j, k]
                qd[_PHI0 + i, _PHI0 + j] += sg * mfrac
    return 0


@cython.cfunc
def record_transition(
    c: cython.double[:, :],
    f: cython.double[:],
    params: cython.double[:],
    dt: cython.double,
    mfrac: cython.double,
    fbx: cython.double,
    qv: cython.double,
    qa: cython.double[:],
    tr: cython.double[:],
) -> cython.int:
    """What ``transition`` was given, into ``tr`` (TRC): c (9, row-major), f (3),
    fbx, dt, mfrac, params (13), qv, qa (3), so that the smoother rebuilds Phi and Q
    exactly."""
    for i in range(3):
        for j in range(3):
            tr[_TR_C + 3 * i + j] = c[i, j]
        tr[_TR_F + i] = f[i]
    tr[_TR_FBX], tr[_TR_DT], tr[_TR_MFRAC] = fbx, dt, mfrac
    for i in range(_EARTH_SIZE):
        tr[_TR_PARAMS + i] = params[i]
    tr[_TR_QV] = qv
    for i in range(3):
        tr[_TR_QA + i] = qa[i]
    return 0


@cython.cfunc
@cython.exceptval(check=False)
def dynamic_qv(
    fb: cython.double[:],
    c: cython.double[:, :],
    params: cython.double[:],
    noise: cython.double[:],
    scale: cython.double,
    dyn_x: cython.double,
    nclip: cython.double,
    range_a: cython.double,
    dt: cython.double,
    cnt: cython.double,
) -> cython.double:
    """An epoch's velocity variance per axis beyond the sensors' white noise, (m/s)^2:
    the calibration residuals' error in proportion to the kinematic acceleration in
    body axes, a_b = f_b - C^T (0, 0, g0) with ``fb`` the epoch's mean specific force,
    ``c`` C_b^f and g0 the origin's normal gravity (each axis' column of residuals,
    ``noise``'s N_DYN times ``scale``, times that axis' acceleration squared times
    ``dt``: ``ins.imu.ImuSpec.dynamic_var``; the body-x column's only with ``dyn_x``,
    when the filter's DK states do not estimate it), and each of the ``nclip`` clipped
    readings' error, up to the accelerometers' range ``range_a`` over its sample
    period (``dt / cnt``)."""
    g0 = params[_E_GAMMA]
    ax = fb[0] - g0 * c[2, 0]
    ay = fb[1] - g0 * c[2, 1]
    az = fb[2] - g0 * c[2, 2]
    q = (
        scale
        * (
            dyn_x * noise[_N_DYN0] * ax * ax
            + noise[_N_DYN0 + 1] * ay * ay
            + noise[_N_DYN0 + 2] * az * az
        )
        * dt
    )
    if nclip > 0.0:
        q += nclip * (range_a * dt / cnt) * (range_a * dt / cnt)
    return q


@cython.nogil
@cython.ccall
def rebuild_transition(
    tr: cython.double[:],
    noise: cython.double[:],
    phi: cython.double[:, :],
    qd: cython.double[:, :],
    work: cython.double[:, :, ::1],
) -> cython.int:
    """Phi and Q from ``record_transition``'s ``tr``: the filter's, bit for bit
    (``work`` (3, NX, NX) scratch)."""
    cv: cython.double[:, :] = work[2, 0:3, 0:3]
    for i in range(3):
        for j in range(3):
            cv[i, j] = tr[_TR_C + 3 * i + j]
    transition(
        cv,
        tr[_TR_F : _TR_F + 3],
        tr[_TR_PARAMS:_TR_QV],
        noise,
        tr[_TR_DT],
        tr[_TR_MFRAC],
        tr[_TR_FBX],
        tr[_TR_QV],
        tr[_TR_QA : _TR_QA + 3],
        phi,
        qd,
        work,
    )
    return 0


@cython.nogil
@cython.ccall
def propagate(
    P: cython.double[:, ::1],
    phi: cython.double[:, ::1],
    qd: cython.double[:, ::1],
    work: cython.double[:, :, ::1],
) -> cython.int:
    """P <- Phi P Phi^T + Q (in place; ``work`` (>= 2, n, n) scratch; ``work[0]`` is
    left holding Phi P of the P given, which the smoother uses).

    M = (Phi P) Phi^T is summed as its transpose, Phi (Phi P)^T: element (j, i) of
    that is element (i, j) of M, the same products (a b = b a) summed in the same
    order, so the same bits, and both products skip Phi's zeros (``mm``)."""
    n = P.shape[0]
    tmp: cython.double[:, ::1] = work[0]
    tmpt: cython.double[:, ::1] = work[1]
    mm(phi, P, tmp)
    for i in range(n):
        for j in range(n):
            tmpt[i, j] = tmp[j, i]
    mm(phi, tmpt, P)  # M^T; the symmetrised sum below is the same either way round
    for i in range(n):
        for j in range(i, n):
            v = 0.5 * (P[i, j] + P[j, i]) + qd[i, j]
            P[i, j] = v
            P[j, i] = v
    return 0


@cython.cfunc
def _scalar_update(
    P: cython.double[:, :],
    x: cython.double[:],
    j: cython.Py_ssize_t,
    sign: cython.double,
    z: cython.double,
    r: cython.double,
    k: cython.double[:],
    row: cython.double[:],
) -> cython.double:
    """Measurement z = sign * x[j] + noise (var r): x and P updated in place; returns
    the normalised innovation squared (innovation^2 over its predicted variance; -1
    when the row could not be taken)."""
    n = P.shape[0]
    s = P[j, j] + r
    if not s > 0.0:
        return -1.0
    innov = z - sign * x[j]
    for i in range(n):
        k[i] = sign * P[i, j] / s
    for i in range(n):
        row[i] = sign * P[j, i]
    for i in range(n):
        x[i] += k[i] * innov
        for m in range(n):
            P[i, m] -= k[i] * row[m]
    for i in range(n):
        for m in range(i + 1, n):
            v = 0.5 * (P[i, m] + P[m, i])
            P[i, m] = v
            P[m, i] = v
    return innov * innov / s


@cython.cfunc
def _row_update(
    P: cython.double[:, :],
    x: cython.double[:],
    h: cython.double[:],
    z: cython.double,
    r: cython.double,
    ph: cython.double[:],
) -> cython.double:
    """Measurement z = h . x + noise (var r) for a general row ``h`` (_NX): x and P
    updated in place; returns the normalised innovation squared (-1: not taken)."""
    n = P.shape[0]
    s: cython.double
    for i in range(n):
        s = 0.0
        for m in range(n):
            s += P[i, m] * h[m]
        ph[i] = s
    s = r
    innov = z
    for i in range(n):
        s += h[i] * ph[i]
        innov -= h[i] * x[i]
    if not s > 0.0:
        return -1.0
    for i in range(n):
        kk = ph[i] / s
        x[i] += kk * innov
        for m in range(i, n):
            v = P[i, m] - kk * ph[m]
            P[i, m] = v
            P[m, i] = v
    return innov * innov / s


@cython.ccall
def apply_correction(
    state: cython.double[:], bias: cython.double[:], kx: cython.double[:], x: cython.double[:]
) -> cython.int:
    """Feed the error estimate ``x`` (_NX) back into the mechanization state, the
    biases and the body-x sensitivity ``kx``."""
    fx_prev = state[_F0]
    for i in range(3):
        kx[i] -= x[_DK0 + i]
        state[_R0 + i] -= x[_DR0 + i]
        state[_V0 + i] -= x[_DV0 + i]
        bias[_BA0 + i] -= x[_DBA0 + i]
        bias[_BG0 + i] -= x[_DBG0 + i]
        # the held previous sample was corrected with the old bias and sensitivity
        state[_F0 + i] += x[_DBA0 + i] + x[_DK0 + i] * fx_prev
        state[_W0 + i] += x[_DBG0 + i]
    # q_true = exp(-phi/2) (x) q_est
    hw, hx, hy, hz = 1.0, -0.5 * x[_PHI0], -0.5 * x[_PHI0 + 1], -0.5 * x[_PHI0 + 2]
    qw, qx, qy, qz = state[_Q0], state[_Q0 + 1], state[_Q0 + 2], state[_Q0 + 3]
    nw, nx, ny, nz = quat_product(hw, hx, hy, hz, qw, qx, qy, qz)
    inv = 1.0 / sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    state[_Q0], state[_Q0 + 1] = nw * inv, nx * inv
    state[_Q0 + 2], state[_Q0 + 3] = ny * inv, nz * inv
    return 0


# ---------------------------------------------------------------- the filter
@cython.cclass
class Workspace:
    """The filter's work arrays, allocated once (no allocation per epoch); a C
    struct of typed views, so that an epoch's close reads them without converting
    an array each (a dozen conversions an epoch were a tenth of the filter's time)."""

    c: cython.double[:, :]
    phi: cython.double[:, ::1]
    qd: cython.double[:, ::1]
    work: cython.double[:, :, ::1]
    x: cython.double[:]
    k: cython.double[:]
    row: cython.double[:]
    f: cython.double[:]
    fb: cython.double[:]
    wb: cython.double[:]
    H: cython.double[:, :]
    z: cython.double[:]
    r: cython.double[:]
    unit: cython.long[:]
    sample: cython.double[:, ::1]
    ref: cython.double[:]  # the detector's rate at rest and the variance of its mean
    var_m: cython.double[:]
    qa: cython.double[:]  # the epoch's attitude variance beyond the gyros' white noise
    ctx: EpochContext

    def __init__(self, state, wb_size: int = 3) -> None:
        c, wb = np.empty((3, 3)), np.empty(wb_size)
        self.c = c
        self.phi = np.empty((_s.NX, _s.NX))
        self.qd = np.empty((_s.NX, _s.NX))
        self.work = np.empty((3, _s.NX, _s.NX))
        self.x = np.zeros(_s.NX)
        self.k = np.empty(_s.NX)
        self.row = np.empty(_s.NX)
        self.f = np.empty(3)
        self.fb = np.empty(3)
        self.wb = wb
        self.H = np.zeros((MAX_ROWS, _s.NX))
        self.z = np.empty(MAX_ROWS)
        self.r = np.empty(MAX_ROWS)
        self.unit = np.full(MAX_ROWS, -1, dtype=np.int64)
        self.sample = np.empty((1, _s.SAMPLE_COLS))
        self.ref = np.empty(3)
        self.var_m = np.empty(3)
        self.qa = np.zeros(3)
        self.ctx = EpochContext(state, c, wb, np.zeros(_s.EARTH_SIZE), np.zeros(_s.NOISE_SIZE))


@cython.cfunc
def close_epoch(
    state: cython.double[:],
    params: cython.double[:],
    bias: cython.double[:],
    kx: cython.double[:],
    P: cython.double[:, ::1],
    acc: cython.double[:],
    noise: cython.double[:],
    t: cython.double,
    phase_ok: cython.bint,
    measurements: list,
    ws: Workspace,
    tr: cython.double[:],
    pf: cython.double[:],
    dx: cython.double[:],
    cfg: cython.double[:],
) -> cython.double:
    """Close the epoch the accumulator ``acc`` holds, ending at sample time ``t``:
    propagate P, take the rows the ``measurements`` have for it, feed the correction
    back, record it (``tr``, ``pf``, ``dx``) and reset the accumulator. Returns the
    update kind: UPD_REST at rest, UPD_KNOWN with a known point or a GNSS fix at rest,
    UPD_GNSS with a fix while moving, else UPD_NONE."""
    c: cython.double[:, :] = ws.c
    phi: cython.double[:, ::1] = ws.phi
    qd: cython.double[:, ::1] = ws.qd
    x: cython.double[:] = ws.x
    fb: cython.double[:] = ws.fb
    wb: cython.double[:] = ws.wb
    f: cython.double[:] = ws.f
    H: cython.double[:, :] = ws.H
    z: cython.double[:] = ws.z
    r: cython.double[:] = ws.r
    unit: cython.long[:] = ws.unit
    kbuf: cython.double[:] = ws.k
    row: cython.double[:] = ws.row
    work: cython.double[:, :, ::1] = ws.work
    upd: cython.double
    for i in range(_NX):
        x[i] = 0.0
    dt = t - acc[_A_TPREV]
    cnt = acc[_A_COUNT]
    _dcm(state[_Q0 : _Q0 + 4], c)
    fvar: cython.double = 0.0
    for k in range(3):
        fb[k] = acc[_A_F + k] / cnt
        wb[k] = acc[_A_W + k] / cnt
        # the spread of the specific force in the epoch beyond the sensor's noise
        fvar += max(acc[_A_F2 + k] / cnt - fb[k] * fb[k] - cfg[_C_SA] * cfg[_C_SA], 0.0)
    for i in range(3):
        f[i] = 0.0
        for k in range(3):
            f[i] += c[i, k] * fb[k]
    mfrac = 1.0 - acc[_A_HELD] / cnt
    qv = dynamic_qv(
        fb, c, params, noise, cfg[_C_DYN], cfg[_C_DYN_X], acc[_A_SAT], cfg[_C_RANGE_A], dt, cnt
    )
    qa: cython.double[:] = ws.qa
    for i in range(3):
        qa[i] = 0.0
        for k in range(3):
            qa[i] += cfg[_C_GDYN0 + 3 * i + k] * wb[k] * wb[k]
        qa[i] *= dt
    transition(c, f, params, noise, dt, mfrac, fb[0], qv, qa, phi, qd, work)
    record_transition(c, f, params, dt, mfrac, fb[0], qv, qa, tr)
    propagate(P, phi, qd, work)
    ctx: EpochContext = ws.ctx
    ctx.state, ctx.params, ctx.noise = state, params, noise
    ctx.dt = dt
    ctx.P = P
    ctx.fvar = fvar
    ctx.marked = phase_ok
    ctx.at_rest = acc[_A_STAT] > 0.5
    ctx.rolling = (not phase_ok) and acc[_A_ANYSTAT] < 0.5
    n: cython.Py_ssize_t = 0
    i0: cython.Py_ssize_t
    known: cython.bint = False
    fixed: cython.bint = False
    meas: Measurement
    nis: cython.double
    for m in measurements:
        meas = m
        i0 = n
        got: cython.Py_ssize_t = meas.rows(ctx, H, z, r, unit, n)
        if got and isinstance(m, KnownPoint):
            known = True
        if got and isinstance(m, Gnss):
            fixed = True
        n += got
        # its rows taken in turn (one after the other: their NIS add up to the
        # vector's), and their consistency counted on the measurement
        for i in range(i0, n):
            j = unit[i]
            if j >= 0:
                nis = _scalar_update(P, x, j, H[i, j], z[i], r[i], kbuf, row)
                H[i, j] = 0.0  # the row buffer is zero outside a unit row's one entry
            else:
                nis = _row_update(P, x, H[i], z[i], r[i], kbuf)
            unit[i] = -1
            if nis >= 0.0:
                meas.nis += nis
                meas.nrows += 1
    if n:
        apply_correction(state, bias, kx, x)
    upd = UPD_NONE
    if ctx.at_rest:
        upd = UPD_KNOWN if known or fixed else UPD_REST
        acc[_A_NSTAY] += 1.0
    elif fixed:
        upd = _UPD_GNSS
    pack_sym(P, pf)
    for k in range(_NX):
        dx[k] = x[k]
    acc[_A_EPOCH] += 1.0
    acc[_A_COUNT] = 0.0
    acc[_A_TPREV] = t
    acc[_A_STAT] = 1.0
    acc[_A_HELD] = 0.0
    acc[_A_ANYSTAT] = 0.0
    acc[_A_SAT] = 0.0
    for k in range(3):
        acc[_A_W + k] = 0.0
        acc[_A_F + k] = 0.0
        acc[_A_F2 + k] = 0.0
    return upd


def run(
    state: cython.double[::1],
    params: cython.double[::1],
    bias: cython.double[::1],
    kx: cython.double[:],
    P: cython.double[:, ::1],
    acc: cython.double[:],
    noise: cython.double[:],
    cfg: cython.double[:],
    detector: Detector,
    samples: cython.double[:, :],
    phase_ok: cython.bint,
    out: cython.double[:, ::1],
    flags: cython.uchar[::1],
    sig: cython.double[:, :],
    stat: cython.uchar[:],
    epoch_id: cython.double[:],
    max_gap: cython.double,
    rec_tr: cython.double[:, :],
    rec_pf: cython.double[:, :],
    rec_dx: cython.double[:, :],
    rec_t: cython.double[:],
    rec_upd: cython.double[:],
    measurements: list,
    ws: Workspace,
):
    """Integrate ``samples`` (n, 7) and run the filter over them.

    ``phase_ok``: the marks say the platform is at rest (the measurements at rest may
    apply where ``detector`` agrees: it is fed every accepted sample). Writes per
    sample the mechanization row ``out``, ``flags``, ``sig`` (sigma_h, sigma_v from the
    current covariance), ``stat`` (1 if the detector says stationary) and ``epoch_id``
    (the epoch that closes the sample's interval). Records each closed epoch in the
    ``rec_*`` arrays.
    Returns (samples consumed, epochs recorded, samples flagged): it stops early
    right after the epoch at which the stay's count of epochs at rest reaches
    ``acc[_A_SETTLE]``, and (``cfg[C_BREAK_GNSS]``) right after one that took a fix
    while moving.
    """
    m = cfg[_C_M]
    upd: cython.double
    ref: cython.double[:] = ws.ref
    var_m: cython.double[:] = ws.var_m
    ne: cython.Py_ssize_t = 0
    nflag: cython.int = 0
    c: cython.double[:, :] = ws.c
    rowv: cython.double[:, ::1] = ws.sample
    n = samples.shape[0]
    i: cython.Py_ssize_t = 0
    while i < n:
        # detector on the raw sample (before integrating it: a sample at rest is
        # integrated with its attitude held)
        good: cython.bint = True
        for ch in range(_SAMPLE_COLS):
            if not isfinite(samples[i, ch]):
                good = False
        s_ok: cython.bint = False
        if good and samples[i, _ST] > state[_T]:
            for ch in range(6):
                detector.row[ch] = samples[i, _SF0 + ch]
            s_ok = detector.push() and detector.still_stat()
            if s_ok and cfg[_C_TURNS] != 0.0:
                # still, unless it turns: the mean rate against the bias estimate and
                # the Earth rate (a cart turned by hand at a stop)
                _dcm(state[_Q0 : _Q0 + 4], c)
                for k in range(3):
                    ref[k] = bias[_BG0 + k] + (
                        c[0, k] * params[_E_OMEGA0]
                        + c[1, k] * params[_E_OMEGA0 + 1]
                        + c[2, k] * params[_E_OMEGA0 + 2]
                    )
                    var_m[k] = noise[_N_GYRO0 + k] / cfg[_C_TWIN] + P[_DBG0 + k, _DBG0 + k]
                s_ok = detector.still_turn(ref, var_m)
        hold: cython.bint = s_ok and phase_ok and state[_PRIMED] != 0.0
        # the specific force with the estimated body-x sensitivity taken out
        for ch in range(_SAMPLE_COLS):
            rowv[0, ch] = samples[i, ch]
        fx = samples[i, _SF0] - bias[_BA0]
        for k in range(3):
            rowv[0, _SF0 + k] -= kx[k] * fx
        if hold:
            # at rest the true rate is the Earth rate: hold the attitude
            _dcm(state[_Q0 : _Q0 + 4], c)
            for k in range(3):
                rowv[0, _SW0 + k] = bias[_BG0 + k] + (
                    c[0, k] * params[_E_OMEGA0]
                    + c[1, k] * params[_E_OMEGA0 + 1]
                    + c[2, k] * params[_E_OMEGA0 + 2]
                )
        fl = integrate(state, params, bias, rowv, out[i : i + 1], flags[i : i + 1], max_gap)
        for ch in range(6):
            out[i, _RAW0 + _SF0 + ch] = samples[i, _SF0 + ch]
        nflag += fl
        epoch_id[i] = acc[_A_EPOCH] + 1.0
        sig[i, 0] = sqrt(max(P[_DR0, _DR0] + P[_DR0 + 1, _DR0 + 1], 0.0))
        sig[i, 1] = sqrt(max(P[_DR0 + 2, _DR0 + 2], 0.0))
        if flags[i] & (_REJECTED | _BACKWARDS):
            stat[i] = 0
            i += 1
            continue
        stat[i] = s_ok
        t = samples[i, _ST]
        if acc[_A_TPREV] == -INFINITY:
            acc[_A_TPREV] = t  # the go sample: the start of the first epoch
            i += 1
            continue
        if not (s_ok and phase_ok):
            acc[_A_STAT] = 0.0
        if s_ok:
            acc[_A_ANYSTAT] = 1.0
        for k in range(3):
            fk = rowv[0, _SF0 + k] - bias[_BA0 + k]
            acc[_A_F + k] += fk
            acc[_A_F2 + k] += fk * fk
            acc[_A_W + k] += samples[i, _SW0 + k] - bias[_BG0 + k]
        acc[_A_COUNT] += 1.0
        for k in range(3):
            if fabs(samples[i, _SF0 + k]) >= _CLIP * cfg[_C_RANGE_A]:
                acc[_A_SAT] += 1.0
                break
        if hold:
            acc[_A_HELD] += 1.0
        i += 1
        if acc[_A_COUNT] < m:
            continue
        # ---------------------------------------------------------- epoch
        upd = close_epoch(
            state,
            params,
            bias,
            kx,
            P,
            acc,
            noise,
            t,
            phase_ok,
            measurements,
            ws,
            rec_tr[ne],
            rec_pf[ne],
            rec_dx[ne],
            cfg,
        )
        rec_t[ne] = t
        rec_upd[ne] = upd
        ne += 1
        if upd > 0.0 and acc[_A_NSTAY] == acc[_A_SETTLE]:
            break
        if upd == _UPD_GNSS and cfg[_C_BREAK_GNSS] != 0.0:
            break
    return i, ne, nflag
