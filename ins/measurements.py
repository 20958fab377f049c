"""The filter's measurements (a compiled module, see ``ins.kernels``): small pieces
behind one interface, each asked at an epoch's close for the rows it has.

``Measurement.rows`` writes rows of z = H x + noise of the error state x (slots named
in ``ins.state``: DR, DV, PHI, DBA, DBG, DK) from what ``EpochContext`` shows of the
epoch; ``ins.eskf.close_epoch`` takes them as scalar updates and adds each row's
normalised innovation squared to its measurement's ``nis`` (``nrows`` rows), the
filter's test of its own consistency. ``Zupt`` (at a stay the velocity is zero),
``Zaru`` (at rest the rate is the Earth rate), ``KnownPoint`` (the
platform stands on known coordinates), ``Nhc`` (a wheeled trailer neither slides nor
leaves the road) and ``Gnss`` (a receiver's fix of its antenna) are the filter's
(``ins.strategies.smoothing``). Fixed frame unless
noted, SI units.
"""

from __future__ import annotations

import numpy as np

from . import state as _s

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython

_NX = cython.declare(cython.Py_ssize_t, _s.NX)
_V0 = cython.declare(cython.Py_ssize_t, _s.V0)
_R0 = cython.declare(cython.Py_ssize_t, _s.R0)
_DR0 = cython.declare(cython.Py_ssize_t, _s.DR0)
_DV0 = cython.declare(cython.Py_ssize_t, _s.DV0)
_PHI0 = cython.declare(cython.Py_ssize_t, _s.PHI0)
_DBG0 = cython.declare(cython.Py_ssize_t, _s.DBG0)
_T = cython.declare(cython.Py_ssize_t, _s.T)
_E_OMEGA0 = cython.declare(cython.Py_ssize_t, _s.E_OMEGA0)  # Earth.params(): the Earth rate
_N_GYRO0 = cython.declare(cython.Py_ssize_t, _s.N_GYRO0)  # ImuSpec.vector(): gyro density^2
#: s: how long a stay's shaking lasts as velocity (its specific force's spread times it)
MOTION_TAU = 0.25
_MOTION_TAU = cython.declare(cython.double, MOTION_TAU)
#: a zero-velocity innovation of a stay the detector sees move, beyond this many of its
#: predicted variances (chi-square, a degree, 99.99 %), is refused
GATE = 15.1
_GATE = cython.declare(cython.double, GATE)


@cython.cclass
class EpochContext:
    """What a measurement sees at an epoch's close: ``state`` the strap-down state after
    the epoch (fixed frame), ``c`` its C_b^f (3 x 3), ``P`` the error covariance
    propagated to its close (before its updates), ``wb`` the epoch's mean
    bias-corrected body rate (rad/s), ``dt`` its length (s), ``fvar`` the spread of its
    specific force beyond the sensors' noise, summed over the axes ((m/s^2)^2: the
    platform's vibration or sway), ``marked`` the marks say
    the platform stands (a stay), ``at_rest`` every sample at rest by the marks and the
    detector, ``rolling`` the marks say moving and the detector found no sample at
    rest, ``params`` ``Earth.params()``, ``noise`` ``ImuSpec.vector()``."""

    state: cython.double[:]
    c: cython.double[:, :]
    P: cython.double[:, :]
    wb: cython.double[:]
    params: cython.double[:]
    noise: cython.double[:]
    dt: cython.double
    fvar: cython.double
    marked: cython.bint
    at_rest: cython.bint
    rolling: cython.bint

    def __init__(self, state, c, wb, params, noise):
        self.state, self.c, self.wb, self.params, self.noise = state, c, wb, params, noise
        self.P = np.zeros((_NX, _NX))
        self.dt = 0.0
        self.fvar = 0.0
        self.marked = False
        self.at_rest = False
        self.rolling = False


@cython.cclass
class Measurement:
    """A measurement of the error state the filter may take at an epoch's close.

    ``rows(ctx, H, z, r, unit, k)`` writes the rows it has for this epoch from row
    ``k`` on and returns how many: row i is z[i] = H[i] . x + noise of variance r[i];
    ``unit[i]`` is the column j of a row whose only nonzero is H[i, j] = +-1 (taken as
    a cheaper scalar update), else -1. Return 0 when it does not apply. ``nis`` and
    ``nrows``: the sum of its rows' normalised innovations squared (innovation^2 over
    its predicted variance, about 1 a row when the filter is right) and how many, since
    ``reset``."""

    nis: cython.double  # public (measurements.pxd)
    nrows: cython.int

    def reset(self) -> None:
        self.nis, self.nrows = 0.0, 0

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        return 0


@cython.cclass
class Zupt(Measurement):
    """At a stay the velocity is zero: z = v_est picks DV.

    The crew's marks are the evidence: every epoch they say stopped takes it. Where
    the detector agrees (``at_rest``) its 1-sigma is ``sigma`` m/s; where it sees
    motion, the platform stands but moves about its stand (a foot rolls from heel to
    toe, a cart is turned by hand about a wheel): the velocity of a point ``lever`` m
    from the axis it turns about, ``lever |w|`` with w the epoch's mean rate, and what
    the epoch's shaking can hold, its specific force's spread times ``MOTION_TAU``,
    join the variance; and a row whose innovation is beyond ``GATE`` times its
    predicted variance is not taken: a stay marked where the platform still rolls (a
    mark pressed late) must not stop the filter. ``disagreed`` counts those epochs,
    ``gated`` the rows refused."""

    var: cython.double
    lever2: cython.double
    disagreed: cython.int  # public (measurements.pxd)
    gated: cython.int

    def __init__(self, sigma: float, lever: float = 0.1):
        self.var = sigma * sigma
        self.lever2 = lever * lever
        self.disagreed = 0
        self.gated = 0
        self.reset()

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        if not (ctx.at_rest or ctx.marked):
            return 0
        v = self.var
        if not ctx.at_rest:
            w = ctx.wb
            v += self.lever2 * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
            v += ctx.fvar * (_MOTION_TAU * _MOTION_TAU)
            self.disagreed += 1
        p: cython.double[:, :] = ctx.P
        n: cython.Py_ssize_t = 0
        for i in range(3):
            zi = ctx.state[_V0 + i]
            # the innovation is z - dv, dv zero before the epoch's first update
            if not ctx.at_rest and zi * zi > _GATE * (p[_DV0 + i, _DV0 + i] + v):
                self.gated += 1
                continue
            _unit_row(H, unit, k + n, _DV0 + i, 1.0)
            z[k + n] = zi
            r[k + n] = v
            n += 1
        return n


@cython.cclass
class Zaru(Measurement):
    """At rest the true rate is the Earth rate: the epoch's mean bias-corrected rate
    minus the Earth rate in body axes is -dbg (noise density^2 / dt: the white noise
    averaged over the epoch)."""

    def __init__(self):
        self.reset()

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        if not ctx.at_rest:
            return 0
        c: cython.double[:, :] = ctx.c
        p: cython.double[:] = ctx.params
        for i in range(3):
            e_b = c[0, i] * p[_E_OMEGA0] + c[1, i] * p[_E_OMEGA0 + 1] + c[2, i] * p[_E_OMEGA0 + 2]
            _unit_row(H, unit, k + i, _DBG0 + i, -1.0)
            z[k + i] = ctx.wb[i] - e_b
            r[k + i] = ctx.noise[_N_GYRO0 + i] / ctx.dt
        return 3


@cython.cclass
class KnownPoint(Measurement):
    """The platform stands on a point of known coordinates: once, at the next epoch at
    rest after ``set``, z = r_est - r_known picks DR. ``used`` counts the fixes taken."""

    point: cython.double[:]
    var: cython.double[:]
    pending: cython.bint  # readonly from Python (measurements.pxd)
    used: cython.int  # readonly from Python

    def __init__(self):
        self.point = np.zeros(3)
        self.var = np.ones(3)
        self.pending = False
        self.used = 0
        self.reset()

    def set(self, r, sigma) -> None:
        """Coordinates ``r`` (3,) m, fixed frame, 1-sigma ``sigma`` m (scalar or per axis)."""
        r = np.asarray(r, float).reshape(3)
        s = np.broadcast_to(np.asarray(sigma, float), (3,))
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(s)) and np.all(s > 0)):
            raise ValueError("known point: coordinates must be finite and sigma > 0")
        self.point = r.copy()
        self.var = s * s
        self.pending = True

    def drop(self) -> bool:
        """Forget a pending fix; returns whether there was one."""
        had = self.pending
        self.pending = False
        return had

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        if not (self.pending and ctx.at_rest):
            return 0
        for i in range(3):
            _unit_row(H, unit, k + i, _DR0 + i, 1.0)
            z[k + i] = ctx.state[_R0 + i] - self.point[i]
            r[k + i] = self.var[i]
        self.pending = False
        self.used += 1
        return 3


@cython.ccall
def nhc_row(
    c: cython.double[:, :], v: cython.double[:], j: cython.Py_ssize_t, h: cython.double[:]
) -> cython.double:
    """Row ``h`` (_NX) of the non-holonomic constraint on body axis ``j`` (1: y, 2: z)
    for the nominal attitude ``c`` (C_b^f) and velocity ``v`` (fixed frame); returns
    the measurement z = (C^T v)_j (the truth is 0). See ``Nhc``."""
    for i in range(_NX):
        h[i] = 0.0
    cx, cy, cz = c[0, j], c[1, j], c[2, j]
    h[_DV0], h[_DV0 + 1], h[_DV0 + 2] = cx, cy, cz
    # c_j x v
    h[_PHI0] = cy * v[2] - cz * v[1]
    h[_PHI0 + 1] = cz * v[0] - cx * v[2]
    h[_PHI0 + 2] = cx * v[1] - cy * v[0]
    return cx * v[0] + cy * v[1] + cz * v[2]


@cython.cclass
class Nhc(Measurement):
    """The non-holonomic constraint while rolling: a wheeled trailer neither slides
    sideways nor leaves the road, so the body-frame lateral (y) and vertical (z)
    velocities are zero. The predicted body velocity is C^T v; with
    C_est = (I + [phi x]) C and v_est = v + dv, to first order
    C_est^T v_est - C^T v = C^T dv + C^T [v x] phi, so row j is
    H = [0, c_j^T, (c_j x v)^T, 0, 0, 0] with c_j the j-th column of C, and
    z = (C_est^T v_est)_j. Its noise (``sigma``, ``NavConfig.nhc_sigma``, 0.05 m/s) is
    an assumption, not a sensor figure: taken as white at the epoch rate (50 Hz) it is
    a spectral density sigma^2 dt = 5e-5 (m/s)^2 s, which equals 2 s^2 tau of a lateral
    slip and sway of 1 cm/s rms correlated over 0.25 s (tyre scrub, frame and mount sway
    on asphalt at walking pace). A constant yaw boresight of the IMU on the trailer is
    not noise: it reads as v sin(delta) (2.4 cm/s per degree at 1.4 m/s) and must be
    calibrated out. Within a segment the constraint ties the attitude to the velocity
    direction; it cannot observe a heading error the velocity shares (a rotated
    segment), only the velocity error a tilt or a heading drift since the segment's
    ramps causes."""

    var: cython.double

    def __init__(self, sigma: float):
        self.var = sigma * sigma
        self.reset()

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        if not ctx.rolling:
            return 0
        v: cython.double[:] = ctx.state[_V0 : _V0 + 3]
        for i in range(2):
            z[k + i] = nhc_row(ctx.c, v, 1 + i, H[k + i])
            r[k + i] = self.var
            unit[k + i] = -1
        return 2


@cython.cclass
class Gnss(Measurement):
    """A GNSS fix of the antenna, ``lever`` m from the IMU in the body frame (x forward,
    y left, z up), taken once at the first epoch's close after ``set``.

    The fix is of time t_f, at or before the close t_e: ``anchor`` is the IMU's position
    at t_f on the nominal of the close (the strategy integrates it back from the
    filter's history), so to first order its error is dr - (t_e - t_f) dv. The antenna
    is r + C l, with C = (I + [phi x]) C_true: its error is dr - [(C l) x] phi, so the
    position rows are H = [I, -(t_e - t_f) I, -[(C l) x], 0, 0, 0] and
    z = anchor + C l - r_fix, with C turned back to t_f by the epoch's mean rate
    (C(t_f) l = C (l - (t_e - t_f) w x l)). The antenna's velocity v + C (w x l) (the
    Earth rate left out): with w_est = w - dbg its rows are
    H = [0, I, -[(C (w x l)) x], 0, C [l x], 0] and z = v_anchor + C (w x l) - v_fix.
    A component whose variance is NaN is not measured (a 2-D fix's height, NMEA's
    vertical velocity). The gate is the strategy's, before ``set`` (``predict`` gives
    the rows it tests). ``used`` counts the fixes taken."""

    fix: cython.double[:]
    var: cython.double[:]
    vel: cython.double[:]
    var_v: cython.double[:]
    anchor: cython.double[:]
    v_anchor: cython.double[:]
    lever: cython.double[:]
    t_fix: cython.double
    pending: cython.bint  # readonly from Python (measurements.pxd)
    used: cython.int  # readonly from Python

    def __init__(self):
        self.fix, self.var = np.zeros(3), np.full(3, np.nan)
        self.vel, self.var_v = np.zeros(3), np.full(3, np.nan)
        self.anchor, self.v_anchor = np.zeros(3), np.zeros(3)
        self.lever = np.zeros(3)
        self.t_fix = 0.0
        self.pending = False
        self.used = 0
        self.reset()

    def set(self, t_fix, anchor, v_anchor, r, var, v, var_v, lever) -> None:
        """A fix at ``t_fix`` (s): the IMU's position ``anchor`` and velocity
        ``v_anchor`` then on the current nominal, the antenna's position ``r`` (m) and
        its variances ``var`` (m^2), its velocity ``v`` (m/s) and ``var_v`` ((m/s)^2;
        NaN: not measured), the ``lever`` arm (m, body). Taken at the next close."""

        def vec(x):
            return np.array(x, float).reshape(3)

        self.t_fix = float(t_fix)
        self.anchor, self.v_anchor, self.fix = vec(anchor), vec(v_anchor), vec(r)
        self.var, self.vel, self.var_v, self.lever = vec(var), vec(v), vec(var_v), vec(lever)
        self.pending = True

    def drop(self) -> bool:
        """Forget a pending fix; returns whether there was one."""
        had = self.pending
        self.pending = False
        return had

    def predict(self, state, c, wb, H, z, r) -> int:
        """The rows the fix would give at a close now (``state``, ``c`` C_b^f, ``wb``
        the body rate, rad/s) into ``H``, ``z``, ``r`` (from row 0): the strategy's gate
        tests them before ``set``. Returns how many; the position's come first."""
        return self._fill(state, c, wb, H, z, r, 0)

    @cython.cfunc
    def _fill(
        self,
        state: cython.double[:],
        c: cython.double[:, :],
        wb: cython.double[:],
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        dt: cython.double = state[_T] - self.t_fix
        lv: cython.double[:] = self.lever
        # w x l (body), the lever turned back to the fix's time, and both in the fixed frame
        wl0 = wb[1] * lv[2] - wb[2] * lv[1]
        wl1 = wb[2] * lv[0] - wb[0] * lv[2]
        wl2 = wb[0] * lv[1] - wb[1] * lv[0]
        la0, la1, la2 = lv[0] - dt * wl0, lv[1] - dt * wl1, lv[2] - dt * wl2
        cl0 = c[0, 0] * la0 + c[0, 1] * la1 + c[0, 2] * la2
        cl1 = c[1, 0] * la0 + c[1, 1] * la1 + c[1, 2] * la2
        cl2 = c[2, 0] * la0 + c[2, 1] * la1 + c[2, 2] * la2
        cw0 = c[0, 0] * wl0 + c[0, 1] * wl1 + c[0, 2] * wl2
        cw1 = c[1, 0] * wl0 + c[1, 1] * wl1 + c[1, 2] * wl2
        cw2 = c[2, 0] * wl0 + c[2, 1] * wl1 + c[2, 2] * wl2
        n: cython.Py_ssize_t = 0
        i: cython.Py_ssize_t
        j: cython.Py_ssize_t
        for i in range(3):
            if not self.var[i] > 0.0:
                continue
            for j in range(_NX):
                H[k + n, j] = 0.0
            H[k + n, _DR0 + i] = 1.0
            H[k + n, _DV0 + i] = -dt
            _cross_row(H, k + n, i, cl0, cl1, cl2, -1.0)
            z[k + n] = self.anchor[i] + (cl0, cl1, cl2)[i] - self.fix[i]
            r[k + n] = self.var[i]
            n += 1
        for i in range(3):
            if not self.var_v[i] > 0.0:
                continue
            for j in range(_NX):
                H[k + n, j] = 0.0
            H[k + n, _DV0 + i] = 1.0
            _cross_row(H, k + n, i, cw0, cw1, cw2, -1.0)
            # C [l x] on the gyro bias: row i of C times [l x]
            H[k + n, _DBG0] = c[i, 1] * lv[2] - c[i, 2] * lv[1]
            H[k + n, _DBG0 + 1] = c[i, 2] * lv[0] - c[i, 0] * lv[2]
            H[k + n, _DBG0 + 2] = c[i, 0] * lv[1] - c[i, 1] * lv[0]
            z[k + n] = self.v_anchor[i] + (cw0, cw1, cw2)[i] - self.vel[i]
            r[k + n] = self.var_v[i]
            n += 1
        return n

    @cython.ccall
    def rows(
        self,
        ctx: EpochContext,
        H: cython.double[:, :],
        z: cython.double[:],
        r: cython.double[:],
        unit: cython.long[:],
        k: cython.Py_ssize_t,
    ) -> cython.Py_ssize_t:
        if not self.pending:
            return 0
        n = self._fill(ctx.state, ctx.c, ctx.wb, H, z, r, k)
        for i in range(n):
            unit[k + i] = -1
        self.pending = False
        self.used += 1
        return n


@cython.cfunc
def _cross_row(
    H: cython.double[:, :],
    row: cython.Py_ssize_t,
    i: cython.Py_ssize_t,
    a0: cython.double,
    a1: cython.double,
    a2: cython.double,
    sign: cython.double,
) -> cython.int:
    """Row ``i`` of ``sign`` [a x] into the attitude columns of H's row ``row``."""
    if i == 0:
        H[row, _PHI0 + 1] = -sign * a2
        H[row, _PHI0 + 2] = sign * a1
    elif i == 1:
        H[row, _PHI0] = sign * a2
        H[row, _PHI0 + 2] = -sign * a0
    else:
        H[row, _PHI0] = -sign * a1
        H[row, _PHI0 + 1] = sign * a0
    return 0


@cython.cfunc
def _unit_row(
    H: cython.double[:, :],
    unit: cython.long[:],
    i: cython.Py_ssize_t,
    j: cython.Py_ssize_t,
    sign: cython.double,
) -> cython.int:
    H[i, j] = sign
    unit[i] = j
    return 0
