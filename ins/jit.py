"""Compiled or plain kernels, chosen once per process.

The hot loops of ``ins.strapdown`` are plain Python written so that numba can
compile them. Compiled, they run millions of samples a second (whole-file replay,
studies); plain, they keep up with 500 Hz many times over in a fraction of the
memory, since importing numba and LLVM costs the daemon about 60 MB of a small
board's RAM. Both give bit-identical results: the same IEEE operations in the same
order (no fast-math), which a test checks.

Kernels are decorated with :func:`kernel`; the choice is made at the first call of
any of them (or by :func:`resolve`): compiled unless ``INSD_JIT=0`` in the
environment or ``resolve(False)`` was called first.
"""

from __future__ import annotations

import functools
import os

_kernels: list[_Kernel] = []
_mode: bool | None = None  # None until resolved; True compiled, False plain


class _Kernel:
    """A function that becomes a numba dispatcher or stays plain at resolution."""

    def __init__(self, fn, options: dict) -> None:
        self.py_func = fn
        self._options = options
        self._impl = None
        functools.update_wrapper(self, fn)

    def __call__(self, *args):
        impl = self._impl
        if impl is None:
            resolve()
            impl = self._impl
        return impl(*args)


def kernel(fn=None, **options):
    """Decorator: ``@kernel`` or ``@kernel(cache=True, nogil=True)``."""
    if fn is None:
        return lambda f: kernel(f, **options)
    k = _Kernel(fn, options)
    _kernels.append(k)
    return k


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
    if compiled:
        from numba import njit

        for k in _kernels:
            k._impl = njit(**k._options)(k.py_func)
    else:
        for k in _kernels:
            k._impl = k.py_func
    # Kernels call each other through their module's globals: point those at the
    # implementations, which numba can type and plain Python calls directly.
    for k in _kernels:
        g = k.py_func.__globals__
        for name, obj in list(g.items()):
            if isinstance(obj, _Kernel) and obj._impl is not None:
                g[name] = obj._impl
    _mode = compiled
    return compiled


def compiled() -> bool | None:
    """The mode once resolved (None before)."""
    return _mode
