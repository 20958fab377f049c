"""Rauch-Tung-Striebel smoothing of the closed-loop error-state filter.

The filter of ``ins.eskf`` records per epoch k the inputs of its transition (from
which Phi_k, from k-1 to k, its process noise Q_k and the predicted covariance
P-_k = Phi_k P+_{k-1} Phi_k^T + Q_k are rebuilt), the updated covariance P+_k
(packed) and the correction dx_k it fed back. After each feedback the filtered
error relative to the corrected nominal is zero, so the smoothed error e_k
(estimate minus truth, relative to the nominal *after* epoch k's correction) obeys

    e_N = 0,  A_k = P+_k Phi_{k+1}^T (P-_{k+1})^-1,
    e_k = A_k (e_{k+1} + dx_{k+1}),
    P_k = P+_k + A_k (P_{k+1} - P-_{k+1}) A_k^T,

where e_{k+1} + dx_{k+1} is the smoothed error relative to the nominal *before*
the correction at k+1, the one the interval (k, k+1] was integrated on. A sample
inside that interval takes the linear blend of e_k and e_{k+1} + dx_{k+1}.
"""

from __future__ import annotations

import math

import numpy as np

from .eskf import (
    _IU,
    NX,
    _mm,
    _mmt,
    propagate,
    rebuild_transition,
    transitions,
    unpack_sym,
)
from .jit import kernel


# The plain twins (``ins.jit``): numpy, equal to the kernels to rounding.
def _np_solve_spd(a, b, out):
    d = 1.0 / np.sqrt(np.maximum(np.diagonal(a), 1e-300))
    out[:] = d[:, None] * np.linalg.solve(a * d[:, None] * d[None, :], b * d[:, None])


_IU_FLAT = _IU[0] * NX + _IU[1]  # a packed covariance into a flat matrix, and its mirror
_IL_FLAT = _IU[1] * NX + _IU[0]


def _np_rts(tr, pf, dx, a, b, es, ps, noise):
    """The plain twin of ``rts``: what does not depend on the recursion (Phi, Q, the
    predicted covariances and the gains A) for a block of epochs at once, then the
    backward recursion itself."""
    nx = dx.shape[1]
    nb = b - a
    es[nb] = 0.0
    unpack_sym(pf[b], ps[nb])
    hi = b  # epochs k in [lo, hi) are smoothed from k + 1
    while hi > a:
        lo = max(a, hi - 256)
        pk = np.empty((hi - lo, nx, nx))
        pk.reshape(hi - lo, -1)[:, _IU_FLAT] = pf[lo:hi]
        pk.reshape(hi - lo, -1)[:, _IL_FLAT] = pf[lo:hi]
        phi, qd = transitions(tr[lo + 1 : hi + 1], noise)
        pp = phi @ pk @ phi.transpose(0, 2, 1)
        pp = 0.5 * (pp + pp.transpose(0, 2, 1)) + qd
        # A^T = (P-_{k+1})^-1 Phi_{k+1} P+_k, on the diagonally scaled P-
        d = 1.0 / np.sqrt(np.maximum(np.diagonal(pp, axis1=1, axis2=2), 1e-300))
        at = d[:, :, None] * np.linalg.solve(pp * d[:, :, None] * d[:, None, :],
                                             (phi @ pk) * d[:, :, None])  # fmt: skip
        for k in range(hi - 1, lo - 1, -1):
            kk, j = k - a, k - lo
            am = at[j].T
            es[kk] = am @ (es[kk + 1] + dx[k + 1])
            dp = am @ (ps[kk + 1] - pp[j]) @ at[j]
            ps[kk] = pk[j] + 0.5 * (dp + dp.T)
        hi = lo


def _np_correct_samples(rows, eid, a, es, dx, ps, et, pos, vel, cov):
    e = eid.astype(np.int64)
    k0, k1 = e - 1 - a, e - a
    span = et[e] - et[e - 1]
    safe = np.where(span > 0.0, span, 1.0)
    u = np.where(span > 0.0, (rows[:, 0] - et[e - 1]) / safe, 1.0)
    u = np.clip(u, 0.0, 1.0)[:, None]
    for out, c in ((pos, 0), (vel, 3)):
        lo = es[k0, c : c + 3]
        hi = es[k1, c : c + 3] + dx[e, c : c + 3]
        out[:] = rows[:, 1 + c : 4 + c] - (lo + u * (hi - lo))
    cov[:] = (1.0 - u)[:, :, None] * ps[k0, 0:3, 0:3] + u[:, :, None] * ps[k1, 0:3, 0:3]


@kernel(cache=True, nogil=True, plain=_np_solve_spd)
def _solve_spd(a, b, out):
    """out = a^-1 b for symmetric positive definite a (n x n), b (n x n): Cholesky
    on the diagonally scaled matrix (variances span many decades)."""
    n = a.shape[0]
    d = np.empty(n)
    for i in range(n):
        d[i] = 1.0 / math.sqrt(max(a[i, i], 1e-300))
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j] * d[i] * d[j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-18))
            else:
                L[i, j] = s / L[j, j]
    for col in range(b.shape[1]):
        y = np.empty(n)
        for i in range(n):
            s = b[i, col] * d[i]
            for k in range(i):
                s -= L[i, k] * y[k]
            y[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = y[i]
            for k in range(i + 1, n):
                s -= L[k, i] * out[k, col]
            out[i, col] = s / L[i, i]
        for i in range(n):
            out[i, col] *= d[i]


@kernel(cache=True, nogil=True, plain=_np_rts)
def rts(tr, pf, dx, a, b, es, ps, noise):
    """Smooth epochs a..b (inclusive; b the last filtered one): writes the smoothed
    errors ``es`` (b-a+1, nx) and covariances ``ps`` (b-a+1, nx, nx). Phi_{k+1},
    Q_{k+1} and the predicted covariance P-_{k+1} are rebuilt from the recorded
    transition inputs ``tr`` and P+_k (``pf``, packed) by the filter's own
    ``transition`` and ``propagate``, so they are the filter's, bit for bit. The state
    count comes from the arrays, not from ``ins.eskf.NX``: numba caches this kernel
    by this file, and a global of another module would be frozen in it."""
    NX = dx.shape[1]
    nb = b - a
    pk = np.empty((NX, NX))
    pp = np.empty((NX, NX))
    phi = np.empty((NX, NX))
    qd = np.empty((NX, NX))
    tmp2 = np.empty((NX, NX))
    for j in range(NX):
        es[nb, j] = 0.0
    unpack_sym(pf[b], ps[nb])
    tmp = np.empty((NX, NX))
    at = np.empty((NX, NX))
    am = np.empty((NX, NX))
    dp = np.empty((NX, NX))
    for k in range(b - 1, a - 1, -1):
        kk = k - a
        unpack_sym(pf[k], pk)
        rebuild_transition(tr[k + 1], noise, phi, qd)
        for i in range(NX):
            for j in range(NX):
                pp[i, j] = pk[i, j]
        propagate(pp, phi, qd, tmp2)
        # A^T = (P-_{k+1})^-1 Phi_{k+1} P+_k
        _mm(phi, pk, tmp)
        _solve_spd(pp, tmp, at)
        for i in range(NX):
            for j in range(NX):
                am[i, j] = at[j, i]
        for i in range(NX):
            s = 0.0
            for j in range(NX):
                s += am[i, j] * (es[kk + 1, j] + dx[k + 1, j])
            es[kk, i] = s
        for i in range(NX):
            for j in range(NX):
                dp[i, j] = ps[kk + 1, i, j] - pp[i, j]
        _mm(am, dp, tmp)
        _mmt(tmp, am, dp)
        for i in range(NX):
            for j in range(i, NX):
                v = pk[i, j] + 0.5 * (dp[i, j] + dp[j, i])
                ps[kk, i, j] = v
                ps[kk, j, i] = v


@kernel(cache=True, nogil=True, plain=_np_correct_samples)
def correct_samples(rows, eid, a, es, dx, ps, et, pos, vel, cov):
    """Smoothed positions and velocities of sample rows (m, >=7: t, r, v) whose
    intervals are the epochs ``eid`` (in a+1..b, epoch times ``et``): the nominal
    minus the smoothed error blended across the interval, and the blended position
    covariance (m, 3, 3)."""
    for s in range(rows.shape[0]):
        e = int(eid[s])
        k0 = e - 1 - a
        k1 = e - a
        span = et[e] - et[e - 1]
        u = (rows[s, 0] - et[e - 1]) / span if span > 0.0 else 1.0
        u = min(max(u, 0.0), 1.0)
        for j in range(3):
            lo = es[k0, j]
            hi = es[k1, j] + dx[e, j]
            pos[s, j] = rows[s, 1 + j] - (lo + u * (hi - lo))
            lo = es[k0, 3 + j]
            hi = es[k1, 3 + j] + dx[e, 3 + j]
            vel[s, j] = rows[s, 4 + j] - (lo + u * (hi - lo))
            for i in range(3):
                cov[s, i, j] = (1.0 - u) * ps[k0, i, j] + u * ps[k1, i, j]
