"""Rauch-Tung-Striebel smoothing of the closed-loop error-state filter (a compiled
module, see ``ins.kernels``).

The filter of ``ins.eskf`` records per epoch k the inputs of its transition (from
which Phi_k, from k-1 to k, its process noise Q_k and the predicted covariance
P-_k = Phi_k P+_{k-1} Phi_k^T + Q_k are rebuilt by the filter's own ``transition``
and ``propagate``), the updated covariance P+_k (packed) and the correction dx_k it
fed back. After each feedback the filtered error relative to the corrected nominal is
zero, so the smoothed error e_k (estimate minus truth, relative to the nominal
*after* epoch k's correction) obeys

    e_N = 0,  A_k = P+_k Phi_{k+1}^T (P-_{k+1})^-1,
    e_k = A_k (e_{k+1} + dx_{k+1}),
    P_k = P+_k + A_k (P_{k+1} - P-_{k+1}) A_k^T,

where e_{k+1} + dx_{k+1} is the smoothed error relative to the nominal *before*
the correction at k+1, the one the interval (k, k+1] was integrated on. A sample
inside that interval takes the linear blend of e_k and e_{k+1} + dx_{k+1}.
"""

from __future__ import annotations

import numpy as np

from . import state as _s

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython

COMPILED = cython.compiled  # smoothing lets the GIL go (worth a thread) only compiled

if cython.compiled:
    from cython.cimports.ins.eskf import propagate, rebuild_transition
    from cython.cimports.ins.matrix import mm, unpack_sym
    from cython.cimports.libc.math import sqrt
else:
    from math import sqrt

    from .eskf import propagate, rebuild_transition
    from .matrix import mm, unpack_sym

# the slots of ins.state as C integers: the error state's position and velocity, and the
# filter's history rows (time, position, velocity)
_DR0 = cython.declare(cython.Py_ssize_t, _s.DR0)
_DV0 = cython.declare(cython.Py_ssize_t, _s.DV0)
_H_T = cython.declare(cython.Py_ssize_t, _s.H_T)
_H_R0 = cython.declare(cython.Py_ssize_t, _s.H_R0)
_H_V0 = cython.declare(cython.Py_ssize_t, _s.H_V0)


@cython.nogil
@cython.cfunc
def _solve_spd(
    a: cython.double[:, :],
    b: cython.double[:, :],
    out: cython.double[:, ::1],
    d: cython.double[:],
    L: cython.double[:, ::1],
    col: cython.double[:],
) -> cython.int:
    """out = a^-1 b for symmetric positive definite a (n x n), b (n x n): Cholesky
    on the diagonally scaled matrix (variances span many decades).

    Every element takes the operations of the textbook loops (row by row, one column
    of b at a time) in their order, so the same bits; they are only scheduled so that
    the independent ones run side by side: the factor column by column (each element
    of L its terms k = 0, 1, ... as the columns before it are done), the substitutions
    for all the columns of b at once (``col``: n scratch)."""
    n = a.shape[0]
    m = b.shape[1]
    s: cython.double
    lik: cython.double
    for i in range(n):
        d[i] = 1.0 / sqrt(max(a[i, i], 1e-300))
    # L[i, j] = (a_ij d_i d_j - sum_k<j L_ik L_jk) / L_jj, L_jj = sqrt(max(., 1e-18))
    for i in range(n):
        for j in range(i + 1):
            L[i, j] = a[i, j] * d[i] * d[j]
    for k in range(n):
        L[k, k] = sqrt(max(L[k, k], 1e-18))
        for i in range(k + 1, n):
            L[i, k] = L[i, k] / L[k, k]
            col[i] = L[i, k]
        for i in range(k + 1, n):
            lik = col[i]
            for j in range(k + 1, i + 1):
                L[i, j] -= lik * col[j]
    # forward: y_i = (b_i d_i - sum_k<i L_ik y_k) / L_ii, y kept in out; the terms
    # four at a time in one pass over the row (``_sub4``), in order
    for i in range(n):
        s = d[i]
        for c in range(m):
            out[i, c] = b[i, c] * s
        k = 0
        while k + 4 <= i:
            _sub4(out, i, k, L[i, k], k + 1, L[i, k + 1], k + 2, L[i, k + 2], k + 3, L[i, k + 3])
            k += 4
        while k < i:
            lik = L[i, k]
            for c in range(m):
                out[i, c] -= lik * out[k, c]
            k += 1
        s = L[i, i]
        for c in range(m):
            out[i, c] = out[i, c] / s
    # back: x_i = (y_i - sum_k>i L_ki x_k) / L_ii, then scaled by d_i
    for i in range(n - 1, -1, -1):
        k = i + 1
        while k + 4 <= n:
            _sub4(out, i, k, L[k, i], k + 1, L[k + 1, i], k + 2, L[k + 2, i], k + 3, L[k + 3, i])
            k += 4
        while k < n:
            lik = L[k, i]
            for c in range(m):
                out[i, c] -= lik * out[k, c]
            k += 1
        s = L[i, i]
        for c in range(m):
            out[i, c] = out[i, c] / s
    for i in range(n):
        s = d[i]
        for c in range(m):
            out[i, c] *= s
    return 0


@cython.nogil
@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _sub4(
    out: cython.double[:, ::1],
    i: cython.Py_ssize_t,
    k0: cython.Py_ssize_t,
    l0: cython.double,
    k1: cython.Py_ssize_t,
    l1: cython.double,
    k2: cython.Py_ssize_t,
    l2: cython.double,
    k3: cython.Py_ssize_t,
    l3: cython.double,
) -> cython.int:
    """out[i] -= l0 out[k0], then l1 out[k1], l2 out[k2], l3 out[k3] (rows other than i)."""
    v: cython.double
    for c in range(out.shape[1]):
        v = ((out[i, c] - l0 * out[k0, c]) - l1 * out[k1, c]) - l2 * out[k2, c]
        out[i, c] = v - l3 * out[k3, c]
    return 0


def rts(
    tr: cython.double[:, :],
    pf: cython.double[:, :],
    dx: cython.double[:, :],
    a: cython.Py_ssize_t,
    b: cython.Py_ssize_t,
    es: cython.double[:, :],
    pr: cython.double[:, :, :],
    noise: cython.double[:],
    carry: cython.double[:, :] = None,
    carried: cython.bint = False,
) -> cython.int:
    """Smooth epochs a..b (inclusive; b the last filtered one): writes the smoothed
    errors ``es`` (b-a+1, nx) and the position block of the smoothed covariances ``pr``
    (b-a+1, 3, 3) (what the samples take; the whole covariance of an epoch is needed only
    for the epoch before it, and is kept for that alone: 72 bytes an epoch, not 2.6 kB).
    A pass in pieces, from the last back (the same bits as in one): ``carry`` (nx, nx)
    gets epoch a's smoothed covariance, for the piece before; ``carried``: b is not the
    last filtered epoch, its smoothed error is already in ``es[b-a]`` and its smoothed
    covariance in ``carry`` (the piece after this one's, at its first epoch).
    Phi_{k+1}, Q_{k+1} and the predicted covariance P-_{k+1} are rebuilt from the
    recorded transition inputs ``tr`` and P+_k (``pf``, packed) by the filter's own
    ``transition`` and ``propagate``, so they are the filter's, bit for bit."""
    nx = dx.shape[1]
    nb = b - a
    work = np.empty((11, nx, nx))
    pair = np.empty((2, nx, nx))
    ps1: cython.double[:, ::1] = pair[0]  # the smoothed covariance of epoch k + 1
    ps0: cython.double[:, ::1] = pair[1]  # and of epoch k
    pk: cython.double[:, ::1] = work[0]
    pp: cython.double[:, ::1] = work[1]
    phi: cython.double[:, ::1] = work[2]
    qd: cython.double[:, ::1] = work[3]
    tmp: cython.double[:, ::1] = work[4]
    at: cython.double[:, ::1] = work[5]
    am: cython.double[:, ::1] = work[6]
    dp: cython.double[:, ::1] = work[7]
    scratch: cython.double[:, :, ::1] = work[8:11]
    pwork: cython.double[:, :, ::1] = np.empty((2, nx, nx))
    phipk: cython.double[:, ::1] = pwork[0]  # Phi_{k+1} P+_k, left there by propagate
    L: cython.double[:, ::1] = np.empty((nx, nx))
    vec = np.empty((2, nx))
    dv: cython.double[:] = vec[0]
    yv: cython.double[:] = vec[1]
    s: cython.double
    v: cython.double
    keep: cython.bint = carry is not None
    # no Python object below: the GIL is let go, so a thread of its own smooths while
    # the filter goes on (ins.strategies.smoothing)
    with cython.nogil:
        if not carried:
            for j in range(nx):
                es[nb, j] = 0.0
            unpack_sym(pf[b], ps1)
        else:
            for i in range(nx):
                for j in range(nx):
                    ps1[i, j] = carry[i, j]
        _position_block(ps1, pr, nb)
        for k in range(b - 1, a - 1, -1):
            kk = k - a
            unpack_sym(pf[k], pk)
            rebuild_transition(tr[k + 1], noise, phi, qd, scratch)
            for i in range(nx):
                for j in range(nx):
                    pp[i, j] = pk[i, j]
            propagate(pp, phi, qd, pwork)
            # A^T = (P-_{k+1})^-1 Phi_{k+1} P+_k
            _solve_spd(pp, phipk, at, dv, L, yv)
            for i in range(nx):
                for j in range(nx):
                    am[i, j] = at[j, i]
            for i in range(nx):
                s = 0.0
                for j in range(nx):
                    s += am[i, j] * (es[kk + 1, j] + dx[k + 1, j])
                es[kk, i] = s
            for i in range(nx):
                for j in range(nx):
                    dp[i, j] = ps1[i, j] - pp[i, j]
            mm(am, dp, tmp)
            mm(tmp, at, dp)  # (A dP) A^T, A^T being at
            for i in range(nx):
                for j in range(i, nx):
                    v = pk[i, j] + 0.5 * (dp[i, j] + dp[j, i])
                    ps0[i, j] = v
                    ps0[j, i] = v
            _position_block(ps0, pr, kk)
            for i in range(nx):
                for j in range(nx):
                    ps1[i, j] = ps0[i, j]
        if keep:
            for i in range(nx):
                for j in range(nx):
                    carry[i, j] = ps1[i, j]
    return 0


@cython.nogil
@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _position_block(
    p: cython.double[:, ::1], pr: cython.double[:, :, :], k: cython.Py_ssize_t
) -> cython.int:
    """pr[k] = the position block of the covariance ``p``."""
    for i in range(3):
        for j in range(3):
            pr[k, i, j] = p[_DR0 + i, _DR0 + j]
    return 0


def correct_samples(
    rows: cython.double[:, :],
    eid: cython.double[:],
    a: cython.Py_ssize_t,
    es: cython.double[:, :],
    dx: cython.double[:, :],
    pr: cython.double[:, :, :],
    et: cython.double[:],
    pos: cython.double[:, :],
    vel: cython.double[:, :],
    cov: cython.double[:, :, :],
) -> cython.int:
    """Smoothed positions and velocities of the filter's history rows (m, HIST_COLS:
    ``ins.state`` H_T, H_R, H_V) whose intervals are the epochs ``eid`` (in a+1..b,
    epoch times ``et``): the nominal minus the smoothed error blended across the
    interval, and the blended position covariance (m, 3, 3; ``pr``: the epochs' position
    blocks, as ``rts`` gives them)."""
    with cython.nogil:
        for s in range(rows.shape[0]):
            e: cython.Py_ssize_t = cython.cast(cython.Py_ssize_t, eid[s])
            k0 = e - 1 - a
            k1 = e - a
            span = et[e] - et[e - 1]
            u: cython.double = (rows[s, _H_T] - et[e - 1]) / span if span > 0.0 else 1.0
            u = min(max(u, 0.0), 1.0)
            for j in range(3):
                lo = es[k0, _DR0 + j]
                hi = es[k1, _DR0 + j] + dx[e, _DR0 + j]
                pos[s, j] = rows[s, _H_R0 + j] - (lo + u * (hi - lo))
                lo = es[k0, _DV0 + j]
                hi = es[k1, _DV0 + j] + dx[e, _DV0 + j]
                vel[s, j] = rows[s, _H_V0 + j] - (lo + u * (hi - lo))
                for i in range(3):
                    cov[s, i, j] = (1.0 - u) * pr[k0, i, j] + u * pr[k1, i, j]
    return 0
