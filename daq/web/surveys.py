"""The recorded surveys, as the page lists them, and their downloads.

:func:`list_surveys` reads each recording's ``meta.json`` under the recording directory
(one that is damaged is listed as such, with the fields that are good);
:func:`survey_dir` resolves an id from a URL to a recording directory directly under it
(an id is a directory name: letters, digits, ``. _ -``; no separators, no ``..``), or
raises :class:`SurveyNotFound`, or :class:`SurveyRefused` when the directory or a file in
it is a symbolic link out of it (the page serves no file from elsewhere).

:func:`export` writes a survey's post-processed trajectory in one of
``daq.outputs.export``'s formats (``daq.post.trajectory.track_from_recording``, then
``daq.outputs.export.write``: the same as
``insd export DIR``) in a child process, ``python -m daq.web.surveys DIR FORMAT OUT``,
so a long survey's replay runs beside the page, not in it, and its memory goes back
when it is done. A survey still being recorded is exported as far as it is recorded
(its last whole record), and the result says so.
"""

from __future__ import annotations

import asyncio
import errno
import json
import math
import os
import re
import sys
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from daq.outputs.export import FORMATS, SUFFIX
from hal.frames import DEFAULT_RATE_HZ

#: the downloads the page offers (the API takes every one of FORMATS: parquet and arrow
#: too, for a desk rather than a phone)
PAGE_FORMATS = ("geojson", "gpx", "kml", "csv")

SURVEY_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
#: samples a second kept in a download (insd export's default: a point every 14 cm at
#: walking pace)
EXPORT_RATE_HZ = 10.0
EXPORT_TIMEOUT_S = 900.0
#: each of FORMATS's media type (IANA's; Arrow's is its file format, not the stream)
MEDIA = {
    "geojson": "application/geo+json",
    "gpx": "application/gpx+xml",
    "kml": "application/vnd.google-earth.kml+xml",
    "csv": "text/csv",
    "parquet": "application/vnd.apache.parquet",
    "arrow": "application/vnd.apache.arrow.file",
}


class SurveyNotFound(LookupError):
    """No recording by that id (or an id that is not one)."""


class SurveyRefused(SurveyNotFound):
    """A survey that is there and not served (:func:`refusal`); the message says why."""


class ExportFailed(RuntimeError):
    """The export could not be made; the message says why (for the crew)."""


def survey_dir(root: str | Path, sid: str) -> Path:
    """The recording directory of survey ``sid`` directly under ``root``; SurveyNotFound,
    or SurveyRefused saying why when it is there but not served (:func:`refusal`)."""
    if not isinstance(sid, str) or not SURVEY_ID.fullmatch(sid) or ".." in sid:
        raise SurveyNotFound(f"{sid!r} is not a survey id")
    root = Path(root)
    d = root / sid
    try:
        why = refusal(root.resolve(strict=True), d)
    except OSError:  # not there (or unreadable)
        raise SurveyNotFound(f"no survey {sid!r}") from None
    if why:
        raise SurveyRefused(f"survey {sid!r} is not served: {why}")
    if not (d / "stream.rec").is_file():
        raise SurveyNotFound(f"no survey {sid!r}")
    return d


def _resolve(p: Path) -> Path | None:
    """Where ``p`` leads, or None for a loop of symbolic links (a RuntimeError up to
    Python 3.12, an OSError after); OSError when it leads nowhere."""
    try:
        return p.resolve(strict=True)
    except RuntimeError:
        return None
    except OSError as e:
        if e.errno == errno.ELOOP:
            return None
        raise


def refusal(top: Path, d: Path) -> str | None:
    """Why the directory ``d`` directly under the recording directory (``top``, resolved)
    is not served, or None: it or a file in it is a symbolic link out of it, to nothing,
    or a loop (the recorder makes none; the page serves no file from elsewhere).
    OSError when ``d`` is not there."""
    real = _resolve(d)
    if real is None:
        return f"{d.name} is a loop of symbolic links"
    if real.parent != top:
        return f"{d.name} is a symbolic link out of the recording directory"
    with os.scandir(real) as entries:
        for entry in entries:
            if not entry.is_symlink():
                continue
            try:
                target = _resolve(Path(entry.path))
            except OSError:
                target = None
            if target is None or real not in target.parents:
                return f"{entry.name} is a symbolic link out of the survey's directory"
    return None


def _count(v) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v >= 0


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


#: the fields of meta.json the list shows: how each is checked, and what it must be
META_FIELDS = {
    "started_utc": (_number, "a time (Unix s)"),
    "ended_utc": (_number, "a time (Unix s)"),
    "rate_hz": (lambda v: _number(v) and v > 0, "a rate in Hz"),
    "frames": (_count, "a count"),
    "segments": (_count, "a count"),
    "marks": (_count, "a count"),
    "complete": (lambda v: isinstance(v, bool), "true or false"),
}


def read_meta(d: Path) -> tuple[dict, str | None]:
    """A survey's ``meta.json``: its :data:`META_FIELDS` that are good (absent or wrong
    ones left out), and what is wrong with it, or None."""
    try:
        m = json.loads((d / "meta.json").read_bytes())
    except FileNotFoundError:
        return {}, "no meta.json"
    except OSError as e:
        return {}, f"meta.json: {e.strerror or e}"
    except (ValueError, RecursionError):
        return {}, "meta.json is not JSON"
    if not isinstance(m, dict):
        return {}, "meta.json is not a JSON object"
    good, bad = {}, []
    for key, (ok, what) in META_FIELDS.items():
        v = m.get(key)
        if v is None:
            continue
        if ok(v):
            good[key] = v
        else:
            bad.append(f"{key} is {json.dumps(v)[:40]}, not {what}")
    return good, ("meta.json: " + "; ".join(bad)) if bad else None


def list_surveys(root: str | Path | None, live: str | None = None) -> list[dict]:
    """The recorded surveys, newest first: id, start and end (UTC, Unix s), frames,
    duration (s), segments, marks, size (bytes), whether complete and whether being
    recorded now (``live`` is the daemon's current survey); ``damaged``: what is wrong
    with its ``meta.json`` (the fields shown are the good ones), ``refused``: why it is
    not served (:func:`refusal`; then no downloads), else None."""
    if root is None or not Path(root).is_dir():
        return []
    top = Path(root).resolve()
    out = []
    for d in sorted(Path(root).iterdir(), key=lambda p: p.name, reverse=True):
        rec = d / "stream.rec"
        if not SURVEY_ID.fullmatch(d.name):
            continue
        try:
            if not rec.is_file():
                continue
            size = rec.stat().st_size
            refused = refusal(top, d)
        except OSError:
            continue
        m, damaged = read_meta(d)
        rate = float(m.get("rate_hz", DEFAULT_RATE_HZ))
        frames = m.get("frames")
        out.append(
            {
                "id": d.name,
                "started_utc": m.get("started_utc"),
                "ended_utc": m.get("ended_utc"),
                "frames": frames,
                "duration_s": round(frames / rate, 1) if frames else None,
                "segments": m.get("segments"),
                "marks": m.get("marks"),
                "bytes": size,
                "complete": bool(m.get("complete")),
                "recording": d.name == live,
                "damaged": damaged,
                "refused": refused,
                "exports": {}
                if refused
                else {f: f"/api/surveys/{d.name}/export?format={f}" for f in PAGE_FORMATS},
            }
        )
    return out


@dataclass
class Export:
    """A finished download: the file's bytes and what to call it."""

    data: bytes
    filename: str
    media_type: str
    partial: bool
    info: dict = field(default_factory=dict)


_cache: dict[tuple, Export] = {}
_CACHE_ENTRIES = 4


async def export(
    root: str | Path, sid: str, fmt: str, live: str | None = None, timeout: float = EXPORT_TIMEOUT_S
) -> Export:
    """Survey ``sid`` in format ``fmt`` (a child process; see module doc). Raises
    SurveyNotFound, ValueError (an unknown format) or ExportFailed."""
    if fmt not in FORMATS or fmt not in MEDIA:  # all that is needed of it, before a replay
        raise ValueError(f"format {fmt!r}: one of {', '.join(FORMATS)}")
    media = MEDIA[fmt]
    d = survey_dir(root, sid)
    partial = sid == live or not read_meta(d)[0].get("complete", False)
    st = (d / "stream.rec").stat()
    key = (sid, fmt, st.st_size, st.st_mtime_ns)
    if not partial and key in _cache:
        return _cache[key]
    with tempfile.TemporaryDirectory(prefix="insd-export-") as tmp:
        out = Path(tmp) / f"{sid}{SUFFIX[fmt]}"
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "daq.web.surveys",
            str(d),
            fmt,
            str(out),
            stdout=asyncio.subprocess.PIPE,
            stderr=asyncio.subprocess.PIPE,
        )
        try:
            stdout, stderr = await asyncio.wait_for(proc.communicate(), timeout)
        except (TimeoutError, asyncio.CancelledError):
            proc.kill()
            await proc.wait()
            raise
        if proc.returncode != 0 or not out.exists():
            lines = stderr.decode(errors="replace").strip().splitlines()
            raise ExportFailed(lines[-1] if lines else f"the export exited {proc.returncode}")
        info = json.loads(stdout or b"{}")
        data = out.read_bytes()
    name = f"{sid}-so-far{SUFFIX[fmt]}" if partial else f"{sid}{SUFFIX[fmt]}"
    result = Export(data, name, media, partial, info)
    if not partial:
        while len(_cache) >= _CACHE_ENTRIES:
            _cache.pop(next(iter(_cache)))
        _cache[key] = result
    return result


def export_job(directory: str, fmt: str, out: str) -> dict:
    """In the child process: replay, write, and say what was written."""
    from daq.outputs.export import write
    from daq.post.trajectory import track_from_recording
    from daq.record.recorder import RecordingWarning

    t0 = time.monotonic()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RecordingWarning)
        track = track_from_recording(directory, EXPORT_RATE_HZ)
    write(track, fmt, out)
    return {
        "samples": len(track),
        "stops": len(track.stops),
        "known_points": len(track.known_points),
        "seconds": round(time.monotonic() - t0, 2),
        "warnings": [str(w.message) for w in caught],
    }


def main(argv: list[str]) -> int:
    from daq.extras import MissingExtra
    from daq.outputs.export import ExportError

    directory, fmt, out = argv
    try:
        info = export_job(directory, fmt, out)
    except (ExportError, MissingExtra, OSError, ValueError) as e:
        print(f"{Path(directory).name}: {e}", file=sys.stderr)
        return 2
    print(json.dumps(info))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
