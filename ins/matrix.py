"""Small dense matrix work of the filter and the smoother (a compiled module, see
``ins.kernels``): products that skip zeros without changing a bit, and a symmetric
matrix's upper triangle packed for the filter's per-epoch records.
"""

from __future__ import annotations

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from . import cyshim as cython


@cython.nogil
@cython.ccall
def mm(
    a: cython.double[:, ::1], b: cython.double[:, ::1], out: cython.double[:, ::1]
) -> cython.int:
    """out = a b (n x n; ``out`` must not be ``a`` or ``b``). Each element is summed
    over k in order; the innermost loops run over contiguous rows (the compiler
    vectorises them without reordering any sum). A zero a[i, k] is skipped: its
    terms are +-0 (b is finite), and a sum begun at +0 never is -0, so adding them
    changes no bit; Phi and F are mostly zeros. The nonzero a[i, k] of a row are
    taken four at a time, the four terms added one after the other in one pass over
    the row (``_row4``): the same additions in the same order, a quarter of the
    loads and stores of the row."""
    n = a.shape[0]
    aik: cython.double
    a0: cython.double = 0.0
    a1: cython.double = 0.0
    a2: cython.double = 0.0
    k0: cython.Py_ssize_t = 0
    k1: cython.Py_ssize_t = 0
    k2: cython.Py_ssize_t = 0
    cnt: cython.int
    for i in range(n):
        for j in range(n):
            out[i, j] = 0.0
        cnt = 0
        for k in range(n):
            aik = a[i, k]
            if aik == 0.0:
                continue
            if cnt == 0:
                k0, a0 = k, aik
            elif cnt == 1:
                k1, a1 = k, aik
            elif cnt == 2:
                k2, a2 = k, aik
            else:
                _row4(out, i, b, k0, a0, k1, a1, k2, a2, k, aik)
                cnt = 0
                continue
            cnt += 1
        # the last one to three terms, in order
        if cnt > 0:
            _row1(out, i, b, k0, a0)
        if cnt > 1:
            _row1(out, i, b, k1, a1)
        if cnt > 2:
            _row1(out, i, b, k2, a2)
    return 0


@cython.nogil
@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _row1(
    out: cython.double[:, ::1],
    i: cython.Py_ssize_t,
    b: cython.double[:, ::1],
    k0: cython.Py_ssize_t,
    a0: cython.double,
) -> cython.int:
    """out[i] += a0 b[k0] (``mm``'s one term)."""
    for j in range(out.shape[1]):
        out[i, j] += a0 * b[k0, j]
    return 0


@cython.nogil
@cython.cfunc
@cython.inline
@cython.exceptval(check=False)
def _row4(
    out: cython.double[:, ::1],
    i: cython.Py_ssize_t,
    b: cython.double[:, ::1],
    k0: cython.Py_ssize_t,
    a0: cython.double,
    k1: cython.Py_ssize_t,
    a1: cython.double,
    k2: cython.Py_ssize_t,
    a2: cython.double,
    k3: cython.Py_ssize_t,
    a3: cython.double,
) -> cython.int:
    """out[i] += a0 b[k0], then a1 b[k1], a2 b[k2], a3 b[k3] (``mm``'s four terms)."""
    for j in range(out.shape[1]):
        out[i, j] = (((out[i, j] + a0 * b[k0, j]) + a1 * b[k1, j]) + a2 * b[k2, j]) + a3 * b[k3, j]
    return 0


@cython.ccall
def pack_sym(a: cython.double[:, :], p: cython.double[:]) -> cython.int:
    """The upper triangle of symmetric ``a`` (n x n) into ``p`` (n (n + 1) / 2, the
    filter's ``ins.eskf.NP``), row by row."""
    n = a.shape[0]
    k: cython.Py_ssize_t = 0
    for i in range(n):
        for j in range(i, n):
            p[k] = a[i, j]
            k += 1
    return 0


@cython.nogil
@cython.ccall
def unpack_sym(p: cython.double[:], a: cython.double[:, :]) -> cython.int:
    """``a`` (n x n) from ``pack_sym``'s ``p``: bit for bit."""
    n = a.shape[0]
    k: cython.Py_ssize_t = 0
    for i in range(n):
        for j in range(i, n):
            a[i, j] = p[k]
            a[j, i] = p[k]
            k += 1
    return 0
