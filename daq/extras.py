"""The optional parts of insd: which extra of the package installs which library, and
the error that names the extra when a command needs a library that is not installed.

``pip install insd`` is what the daemon on the trailer uses (the board, the navigator,
the stream, the page); the rest is in extras named for what they add (pyproject.toml):
``tables`` (pyarrow), ``grid`` (pyproj), ``export`` (geojson, gpxpy, simplekml),
``study`` (matplotlib), ``noise`` (allantools, scipy, matplotlib), ``dask``
(distributed); ``all`` is every one. Each is imported where it is used, never at start.
"""

from __future__ import annotations

import importlib

#: the extra that installs each optional library (the top-level module's name)
EXTRA = {
    "pyarrow": "tables",
    "pyproj": "grid",
    "geojson": "export",
    "gpxpy": "export",
    "simplekml": "export",
    "matplotlib": "study",
    "allantools": "noise",
    "scipy": "noise",
    "distributed": "dask",
}


class MissingExtra(ImportError):
    """An optional library is not installed; the message says what needs it and which
    extra installs it (``--format geojson needs the 'export' extra (geojson): pip
    install 'insd[export]'``). ``what`` the feature, ``extra`` the extra's name,
    ``hint`` what else would do (``or --no-figures``)."""

    def __init__(self, what: str, module: str, extra: str | None = None, hint: str = "") -> None:
        top = module.split(".")[0]
        self.what, self.extra = what, extra or EXTRA[top]
        super().__init__(
            f"{what} needs the '{self.extra}' extra ({top}): "
            f"pip install 'insd[{self.extra}]'{hint and ', ' + hint}",
            name=top,
        )


def need(module: str, what: str, extra: str | None = None, hint: str = ""):
    """``importlib.import_module(module)``, or MissingExtra saying ``what`` needs it
    when the library is not installed (a library that is there but fails to import
    raises its own error)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] != module.split(".")[0]:
            raise
        raise MissingExtra(what, module, extra, hint) from None


def have(module: str) -> bool:
    """Whether an optional library can be imported (imports it: for a module about to
    be used anyway)."""
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as e:
        if (e.name or "").split(".")[0] != module.split(".")[0]:
            raise
        return False
    return True
