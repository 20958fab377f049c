"""ADC counts to SI by each triad's affine map (a compiled module, see ``ins.kernels``):
the loop over every sample of every read, live and in replay.

``hal.calibration`` folds each triad's model (volts, offsets, sensitivities, axes,
misalignment) into ``si = G @ counts[channels] + h``; this is its one evaluation. Each
output is ``((c0 * G[r, 0] + c1 * G[r, 1]) + c2 * G[r, 2]) + h[r]`` in that order, the
same bits compiled or run as Python, and whatever the batch (a matrix product's
summation order may depend on its size). Built, a 25-frame read costs a few
microseconds where numpy's indexing and products took about a hundred on the live
daemon's cold caches.
"""

from __future__ import annotations

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from ins import cyshim as cython


def triads(
    counts: cython.const[cython.int][:, :],
    chans: cython.const[cython.int][:, :],
    G: cython.const[cython.double][:, :, :],
    h: cython.const[cython.double][:, :],
    out: cython.double[:, :],
    col: cython.Py_ssize_t,
) -> None:
    """``out[i, col + 3k + r]`` = SI of triad ``k``'s axis ``r`` for each sample ``i``.

    ``counts`` int32 (n, nch) ADC counts; ``chans`` int32 (ntriads, 3) the channels of
    each triad, in range of ``nch``; ``G`` (ntriads, 3, 3) SI per count; ``h``
    (ntriads, 3) SI; ``out`` (n, >= col + 3 ntriads) float64."""
    i: cython.Py_ssize_t
    k: cython.Py_ssize_t
    r: cython.Py_ssize_t
    o: cython.Py_ssize_t
    c0: cython.double
    c1: cython.double
    c2: cython.double
    for i in range(counts.shape[0]):
        for k in range(chans.shape[0]):
            # float(): a C double built; as Python, a float, not numpy's scalar
            c0 = float(counts[i, chans[k, 0]])
            c1 = float(counts[i, chans[k, 1]])
            c2 = float(counts[i, chans[k, 2]])
            o = col + 3 * k
            for r in range(3):
                out[i, o + r] = (
                    (c0 * float(G[k, r, 0]) + c1 * float(G[k, r, 1])) + c2 * float(G[k, r, 2])
                ) + float(h[k, r])
