"""The lean install (``pip install insd``, no extras) in an environment that has them
all: on ``PYTHONPATH``, Python imports this at start, and every import of an extra's
library (or of a test tool) then fails as if it were not installed. Inherited by the
processes the daemon starts (the page's server, its exports)."""

import sys

#: every extra's libraries (daq.extras.EXTRA), the libraries they bring, the test tools
BLOCKED = frozenset(
    {
        "pyarrow",
        "pyproj",
        "geojson",
        "gpxpy",
        "simplekml",
        "matplotlib",
        "allantools",
        "scipy",
        "distributed",
        "dask",
        "pandas",
        "selenium",
        "httpx",
    }
)


class _NotInstalled:
    """A finder ahead of all others that refuses the blocked packages."""

    def find_spec(self, name, path=None, target=None):
        if name.partition(".")[0] in BLOCKED:
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return None


sys.meta_path.insert(0, _NotInstalled())
