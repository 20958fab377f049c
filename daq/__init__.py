"""The daemon and the command line: wires hal's samples into ins' navigator."""

from importlib.metadata import PackageNotFoundError, version

try:  # the one source of the version is pyproject.toml, through the installed metadata
    __version__ = version("insd")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "unknown"
