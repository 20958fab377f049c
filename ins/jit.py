"""Compiled or plain kernels, chosen once per process.

The hot loops of ``ins`` (strap-down, filter, smoother, detector) are plain Python
written so that numba can compile them. Compiled, they run millions of samples a
second (whole-file replay, studies); plain, they keep up with 500 Hz in a fraction
of the memory, since importing numba and loading its kernels costs the daemon about
115 MB of a small board's RAM. The strap-down kernels give bit-identical results
either way: the same IEEE operations in the same order (no fast-math), which a test
checks.

Kernels are decorated with :func:`kernel`; the choice is made at the first call of
any of them (or by :func:`resolve`): compiled unless ``INSD_JIT=0`` in the
environment or ``resolve(False)`` was called first.

A kernel may name a ``plain`` twin: numpy code for the plain mode where the loops
written for numba would be slow in Python (the filter's 18 x 18 matrix products).
A twin computes the same thing but not in the same order, so a kernel with one is
equal to its compiled self to rounding, not bit for bit (a survey's positions agree
to nanometres): whoever must reproduce a result exactly (a replay) runs the mode it
was made in.
"""

from __future__ import annotations

import functools
import os

_kernels: list[_Kernel] = []
_mode: bool | None = None  # None until resolved; True compiled, False plain
_unlinked = False  # a kernel bound after the choice whose callers' globals still name it


class _Kernel:
    """A function that becomes a numba dispatcher or stays plain at resolution."""

    def __init__(self, fn, options: dict) -> None:
        self.py_func = fn
        self.plain_func = options.pop("plain", None) or fn
        self._options = options
        self._impl = None
        functools.update_wrapper(self, fn)

    def __call__(self, *args):
        impl = self._impl
        if impl is None:
            resolve()
            impl = self._impl
        if _unlinked:  # by the first call, the late module has bound all its names
            _link()
        return impl(*args)


def kernel(fn=None, **options):
    """Decorator: ``@kernel`` or ``@kernel(cache=True, nogil=True, plain=twin)``
    (numba's options, and the plain-mode twin, see the module docstring)."""
    if fn is None:
        return lambda f: kernel(f, **options)
    k = _Kernel(fn, options)
    _kernels.append(k)
    if _mode is not None:  # a module imported after the choice: bind it now
        global _unlinked
        _bind([k], _mode)
        _unlinked = True
    return k


def _bind(kernels: list[_Kernel], compiled: bool) -> None:
    if compiled:
        from numba import njit

        for k in kernels:
            k._impl = njit(**k._options)(k.py_func)
    else:
        for k in kernels:
            k._impl = k.plain_func


def _link() -> None:
    global _unlinked
    # Kernels call each other through their module's globals: point those at the
    # implementations, which numba can type and plain Python calls directly.
    for k in _kernels:
        g = k.py_func.__globals__
        for name, obj in list(g.items()):
            if isinstance(obj, _Kernel) and obj._impl is not None:
                g[name] = obj._impl
    _unlinked = False


def resolve(compiled: bool | None = None) -> bool:
    """Fix the mode for this process (default: compiled unless INSD_JIT=0) and
    return it. Asking for the other mode once fixed is an error."""
    global _mode
    if compiled is None:
        compiled = _mode if _mode is not None else os.environ.get("INSD_JIT", "1") != "0"
    if _mode is not None:
        if compiled != _mode:
            raise RuntimeError(
                f"kernels already {'compiled' if _mode else 'plain'} in this process"
            )
        return _mode
    _bind(_kernels, compiled)
    _link()
    _mode = compiled
    return compiled


def compiled() -> bool | None:
    """The mode once resolved (None before)."""
    return _mode
