# C-level declarations of ins/measurements.py for the other compiled modules (Cython): the
# filter (ins/eskf.py) fills an EpochContext and asks each Measurement for its rows.
cdef class EpochContext:
    cdef double[:] state
    cdef double[:, :] c
    cdef double[:, :] P
    cdef double[:] wb
    cdef double[:] params
    cdef double[:] noise
    cdef double dt
    cdef double fvar
    cdef bint marked
    cdef bint at_rest
    cdef bint rolling

cdef class Measurement:
    cdef public double nis
    cdef public int nrows
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)

cdef class Zupt(Measurement):
    cdef double var
    cdef double lever2
    cdef public int disagreed
    cdef public int gated
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)

cdef class Zaru(Measurement):
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)

cdef class KnownPoint(Measurement):
    cdef double[:] point
    cdef double[:] var
    cdef readonly bint pending
    cdef readonly int used
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)

cpdef double nhc_row(double[:, :] c, double[:] v, Py_ssize_t j, double[:] h)

cdef class Nhc(Measurement):
    cdef double var
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)

cdef class Gnss(Measurement):
    cdef double[:] fix
    cdef double[:] var
    cdef double[:] vel
    cdef double[:] var_v
    cdef double[:] anchor
    cdef double[:] v_anchor
    cdef double[:] lever
    cdef double t_fix
    cdef readonly bint pending
    cdef readonly int used
    cdef Py_ssize_t _fill(self, double[:] state, double[:, :] c, double[:] wb,
                          double[:, :] H, double[:] z, double[:] r, Py_ssize_t k)
    cpdef Py_ssize_t rows(self, EpochContext ctx, double[:, :] H, double[:] z, double[:] r,
                          long[:] unit, Py_ssize_t k)
