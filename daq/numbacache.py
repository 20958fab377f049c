"""Where numba keeps compiled kernels: a directory per version of ``ins``' sources.

numba invalidates a cached kernel only when the kernel's own source file changes, not
when a kernel it calls in another module does (``ins.eskf.run`` calls
``ins.strapdown.integrate``, ``ins.smoother.rts`` calls ``ins.eskf.propagate``): after
an update that touched only the callee, the caller would silently run old code. So the
daemon and the CLI point ``NUMBA_CACHE_DIR`` (or a per-user default) at a subdirectory
named for a hash of ``ins``' sources. It is an environment variable, read when numba is
imported, so numba stays lazy (the daemon's plain kernels never load it). Directories
of earlier versions are left behind; they can be removed at any time.
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

PREFIX = "insd-"


def source_hash(directory: Path) -> str:
    """12 hex digits of a hash of the ``*.py`` files in ``directory`` (names and bytes)."""
    h = hashlib.sha1()
    for p in sorted(Path(directory).glob("*.py")):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:12]


def cache_dir(environ, directory: Path) -> str:
    """``<base>/insd-<hash>``: ``base`` is ``NUMBA_CACHE_DIR`` (less an ``insd-``
    subdirectory a parent process added), else ``$XDG_CACHE_HOME/insd/numba``."""
    base = environ.get("NUMBA_CACHE_DIR")
    if base and Path(base).name.startswith(PREFIX):
        base = str(Path(base).parent)
    if not base:
        xdg = environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        base = os.path.join(xdg, "insd", "numba")
    return os.path.join(base, PREFIX + source_hash(directory))


def point_numba_cache() -> str | None:
    """Set ``NUMBA_CACHE_DIR`` for this process and its children; the path, or None if
    it cannot be created (numba's own choice stands then)."""
    import ins

    try:
        path = cache_dir(os.environ, Path(ins.__file__).parent)
        os.makedirs(path, exist_ok=True)
    except OSError:
        return None
    os.environ["NUMBA_CACHE_DIR"] = path
    if "numba" in sys.modules:  # already imported: its config read the old value
        sys.modules["numba"].config.CACHE_DIR = path
    return path
