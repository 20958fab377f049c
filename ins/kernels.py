"""The compiled loops: the modules whose per-sample and per-epoch loops are C.

The loops that visit every sample or every filter epoch (the strap-down step, the filter
and its detector, the smoother, the simulator's sensor filters) and every frame of a
serial board (``hal.wire``), the calibration of every sample (``hal.affine``) and the
geodetic coordinates of every published position (``ins.geodetic``) live in the modules
of ``MODULES``: Python annotated with Cython's types. Installed with a C compiler at
hand, each is built into a C extension from its own source; without one the same source
runs as Python. There is one implementation of each formula, and the two give
bit-identical results: the same IEEE operations in the same order
(``-ffp-contract=off``: nothing fused), the same libm. Compiled, a survey of an hour is
navigated and smoothed in seconds and a 500 Hz daemon spends a fraction of a percent of
a core on it; uncompiled it is correct but tens of times slower.

If a compiled module is older than its source in a source tree (an edit not rebuilt:
``make build``), none is used (they call each other at C level): the sources run
instead, with a warning, so code and results always agree. ``INSD_PURE=1`` in the
environment runs the sources too (tests compare).
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import importlib.util
import os
import sys
import warnings
from pathlib import Path

MODULES = (
    "ins.strapdown",
    "ins.matrix",
    "ins.detector",
    "ins.measurements",
    "ins.eskf",
    "ins.smoother",
    "hal.sim.signal",
    "hal.wire",
    "ins.geodetic",
    "hal.affine",
)
_ROOT = Path(__file__).resolve().parents[1]


def _paths(name: str) -> tuple[Path, Path | None]:
    """(source, extension or None) of a module of ``MODULES``."""
    src = _ROOT / (name.replace(".", "/") + ".py")
    for suffix in importlib.machinery.EXTENSION_SUFFIXES:
        ext = src.with_suffix(suffix)
        if ext.exists():
            return src, ext
    return src, None


_sources: bool | None = None  # decided at the first import of one of MODULES
# a source tree (setup.py beside the packages: a checkout, an editable install), where a
# source can be edited after its build. An installed package was built from its own
# sources by pip, and a wheel's files take the time they are unpacked, in any order: a
# source a millisecond newer than its extension there is not an edit.
_SOURCE_TREE = (_ROOT / "setup.py").exists()


def _want_source() -> bool:
    global _sources
    if _sources is None:
        _sources = os.environ.get("INSD_PURE") == "1"
        for name in MODULES:
            src, ext = _paths(name)
            if (
                not _sources
                and _SOURCE_TREE
                and ext is not None
                and src.stat().st_mtime > ext.stat().st_mtime
            ):
                warnings.warn(
                    f"{ext.name} is older than {src.name}: running the sources of "
                    "the compiled loops (rebuild: make build)",
                    stacklevel=4,
                )
                _sources = True
    return _sources


class _SourceFinder(importlib.abc.MetaPathFinder):
    """Imports a module of ``MODULES`` from its source where it must not be compiled."""

    def find_spec(self, fullname, path=None, target=None):
        if fullname not in MODULES or not _want_source():
            return None
        src, _ = _paths(fullname)
        return importlib.util.spec_from_file_location(fullname, src)


def install() -> None:
    """Put the finder in front of the import system (``ins`` does, once)."""
    if not any(isinstance(f, _SourceFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, _SourceFinder())


def compiled() -> dict[str, bool]:
    """Each module of ``MODULES``: runs compiled in this process (imports them)."""
    out = {}
    for name in MODULES:
        mod = importlib.import_module(name)
        out[name] = not str(mod.__file__).endswith(".py")
    return out
