"""The simulated sensors' per-sample filters (a compiled module, see ``ins.kernels``).

Arrays (n, m) float64, one column per axis; times in samples. Each filter is a
function of the whole signal (``lowpass``, ``ar1``) and a stateful object that
takes the signal piece by piece (``LowPass``, ``AR1``): the pieces' outputs,
concatenated, are the whole signal's output bit for bit (the same operations in
the same order, the state carried from one piece's last sample to the next's
first), so a survey can be simulated in chunks of any length.
"""

from __future__ import annotations

import numpy as np

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from ins import cyshim as cython


def _lowpass_into(
    x: cython.double[:, :],
    a: cython.double,
    c: cython.double,
    y: cython.double[:, :],
    last: cython.double[:, :],
    start: cython.int,
) -> cython.int:
    """y from x; ``last`` (2, m) holds x_{-1}, y_{-1} and is set to the last sample's;
    ``start`` 1: the first sample starts the filter (y_0 = x_0), 0: it continues."""
    n: cython.Py_ssize_t = x.shape[0]
    if n == 0:
        return 0
    for j in range(x.shape[1]):
        if start:
            y[0, j] = x[0, j]
        else:
            y[0, j] = a * last[1, j] + (1.0 - c) * x[0, j] + (c - a) * last[0, j]
        for k in range(1, n):
            y[k, j] = a * y[k - 1, j] + (1.0 - c) * x[k, j] + (c - a) * x[k - 1, j]
        last[0, j] = x[n - 1, j]
        last[1, j] = y[n - 1, j]
    return 0


class LowPass:
    """First-order low-pass over successive pieces of an (n, ``m``) signal, exact for
    x linear between samples:
    y_k = a y_{k-1} + (1 - c) x_k + (c - a) x_{k-1}, a = exp(-w dt), c = (1 - a)/(w dt).
    Starts in steady state at the first sample (the sensor was on long before)."""

    def __init__(self, a: float, c: float, m: int = 3) -> None:
        self.a, self.c = a, c
        self.last = np.zeros((2, m))  # x, y of the last sample taken
        self.started = False

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=np.float64)
        y = np.empty_like(x)
        _lowpass_into(x, self.a, self.c, y, self.last, 0 if self.started else 1)
        self.started = self.started or len(x) > 0
        return y


def lowpass(x: np.ndarray, a: float, c: float) -> np.ndarray:
    """``LowPass`` over the whole signal ``x`` (n, m) at once."""
    x = np.asarray(x)
    return LowPass(a, c, x.shape[1])(x)


def _ar1_into(
    w: cython.double[:, :],
    phi: cython.double,
    b: cython.double[:, :],
    last: cython.double[:],
    start: cython.int,
) -> cython.int:
    """b from w; ``last`` (m,) holds b_{-1} and is set to the last sample's;
    ``start`` 1: b_0 = w_0, 0: b_0 = phi b_{-1} + w_0."""
    acc: cython.double
    n: cython.Py_ssize_t = w.shape[0]
    if n == 0:
        return 0
    for j in range(w.shape[1]):
        if start:
            acc = w[0, j]
        else:
            acc = phi * last[j] + w[0, j]
        b[0, j] = acc
        for k in range(1, n):
            acc = phi * acc + w[k, j]
            b[k, j] = acc
        last[j] = acc
    return 0


class AR1:
    """b_k = phi b_{k-1} + w_k, b_0 = w_0 (the initial state), over successive pieces
    of an (n, ``m``) input."""

    def __init__(self, phi: float, m: int = 3) -> None:
        self.phi = phi
        self.last = np.zeros(m)  # b of the last sample
        self.started = False

    def __call__(self, w: np.ndarray) -> np.ndarray:
        w = np.ascontiguousarray(w, dtype=np.float64)
        b = np.empty_like(w)
        _ar1_into(w, self.phi, b, self.last, 0 if self.started else 1)
        self.started = self.started or len(w) > 0
        return b


def ar1(w: np.ndarray, phi: float) -> np.ndarray:
    """``AR1`` over the whole input ``w`` (n, m) at once."""
    w = np.asarray(w)
    return AR1(phi, w.shape[1])(w)
