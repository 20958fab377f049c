"""Binary protocol v1's frames found and read in the bytes of a read (a compiled module,
see ``ins.kernels``): the loop over every frame of every read of a serial board.

Frame layout and CRC: ``hal.protocol_binary``. Built, one call of :func:`scan` costs a
few microseconds a read of 20 frames, where the numpy calls it replaces cost 10 to 35
each on the live daemon's cold caches. Uncompiled, the same code runs a frame at a time
in Python: the same frames, bit for bit (it is integer arithmetic), but slower.
"""

from __future__ import annotations

import binascii

try:
    import cython
except ImportError:  # not built and no Cython: the same code runs uncompiled
    from ins import cyshim as cython

SOF = 0xA5
EOF = 0x5A
HEADER = 2  # SOF, LEN
FIXED = 6  # counter u32 + din u16


def frame_length(nch: int = 6) -> int:
    """Bytes in one frame of ``nch`` channels."""
    return HEADER + FIXED + 3 * nch + 3


def scan(
    buf: cython.uchar[:],
    data,
    n: cython.Py_ssize_t,
    nch: cython.Py_ssize_t,
    raw: cython.uint[:],
    din: cython.ushort[:],
    counts: cython.int[:, :],
) -> tuple:
    """The good frames of ``buf[:n]``, in order (``buf`` and ``data``: the same bytearray,
    read by the loop and sliced for the CRCs), written to ``raw`` (the board's u32
    counters), ``din`` and ``counts`` (i24 sign-extended), each with room for
    ``n // frame length + 1`` frames.

    Returns ``(k, used, bad, crc_errors, steady)``: k frames written; ``used`` bytes
    done with (what follows is a partial frame, kept for the next read); ``bad`` bytes
    skipped outside frames; candidates with a good SOF, LEN and EOF whose CRC failed;
    ``steady`` 1 if each frame's counter is the one before's plus one (mod 2**32).

    A candidate that fails is skipped one byte at a time, so a frame behind garbage or a
    dropped byte is still found; a partial frame whose LEN already rules it out is
    skipped too (the decoder's rules, ``hal.protocol_binary``)."""
    L: cython.Py_ssize_t = frame_length(nch)
    lenb: cython.int = FIXED + 3 * nch
    crc = binascii.crc_hqx
    i: cython.Py_ssize_t = 0
    j: cython.Py_ssize_t
    c: cython.Py_ssize_t
    o: cython.Py_ssize_t
    k: cython.Py_ssize_t = 0
    bad: cython.Py_ssize_t = 0
    crcerr: cython.Py_ssize_t = 0
    steady: cython.int = 1
    r: cython.ulonglong
    prev: cython.ulonglong = 0
    v: cython.int
    while True:
        j = i
        while j < n and buf[j] != SOF:
            j += 1
        if j == n:
            bad += n - i
            i = n
            break
        if j + L > n:  # partial frame: wait unless its LEN already rules it out
            if j + 1 < n and buf[j + 1] != lenb:
                bad += j + 1 - i
                i = j + 1
                continue
            bad += j - i
            i = j
            break
        if buf[j + 1] == lenb and buf[j + L - 1] == EOF:
            if crc(data[j + 1 : j + L - 1], 0xFFFF) == 0:
                bad += j - i
                r = (
                    buf[j + 2]
                    | (buf[j + 3] << 8)
                    | (buf[j + 4] << 16)
                    | (cython.cast(cython.ulonglong, buf[j + 5]) << 24)
                )
                if k and r != ((prev + 1) & 0xFFFFFFFF):
                    steady = 0
                prev = r
                raw[k] = r
                din[k] = buf[j + 6] | (buf[j + 7] << 8)
                o = j + HEADER + FIXED
                for c in range(nch):
                    v = buf[o] | (buf[o + 1] << 8) | (buf[o + 2] << 16)
                    if v >= 0x800000:  # the sign bit of 24
                        v -= 0x1000000
                    counts[k, c] = v
                    o += 3
                k += 1
                i = j + L
                continue
            crcerr += 1
        bad += j + 1 - i
        i = j + 1
    return k, i, bad, crcerr, steady
