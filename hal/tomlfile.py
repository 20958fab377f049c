"""Reading a TOML file, in one wording for whatever stops it.

Every TOML file insd reads (the daemon's config, a calibration, control points, an
IMU description, a route) goes through :func:`read_toml`. One that cannot be read
raises :class:`TomlFileError`, a ValueError whose message starts with the file's path
and says why, with the line and column of a syntax error::

    insd.toml: no such file
    insd.toml: a directory, not a TOML file
    insd.toml: Permission denied
    insd.toml: not UTF-8 (byte 5); TOML files are UTF-8
    insd.toml: line 3, column 9: not valid TOML: Invalid value

The caller puts what it was reading in front (``calibration: ...``) when the path alone
does not say it.
"""

from __future__ import annotations

import re
import tomllib
from pathlib import Path
from typing import Any

# tomllib's message: "<reason> (at line L, column C)" or "<reason> (at end of document)"
_AT = re.compile(
    r"(?P<reason>.*) \(at (?:(?P<line>line \d+, column \d+)|end of document)\)", re.DOTALL
)


class TomlFileError(ValueError):
    """A TOML file that cannot be read; the message starts with its path."""


def read_toml(path: str | Path, what: str = "file") -> dict[str, Any]:
    """The table of the TOML file at ``path``; :class:`TomlFileError` when it is missing
    ("no such ``what``", e.g. "route file"), a directory, unreadable, not UTF-8 or not
    TOML."""
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError as e:
        raise TomlFileError(f"{path}: no such {what}") from e
    except IsADirectoryError as e:
        raise TomlFileError(f"{path}: a directory, not a TOML file") from e
    except OSError as e:
        raise TomlFileError(f"{path}: {e.strerror or e}") from e
    except UnicodeDecodeError as e:
        raise TomlFileError(f"{path}: not UTF-8 (byte {e.start}); TOML files are UTF-8") from e
    except tomllib.TOMLDecodeError as e:
        m = _AT.fullmatch(str(e))
        if m is None:  # a wording of tomllib's this does not know
            raise TomlFileError(f"{path}: not valid TOML: {e}") from e
        where = m["line"] or "at the end"
        raise TomlFileError(f"{path}: {where}: not valid TOML: {m['reason']}") from e
