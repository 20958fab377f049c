"""``insd export SOURCE --format geojson|gpx|kml|csv --out FILE``: a survey's
post-processed trajectory in the formats GIS and GPS software read.

SOURCE is a recording directory of ``insd run`` (replayed exactly, with the settings it
was recorded with) or a CSV of samples (navigated with the navigation flags, as ``insd
replay FILE`` does). The origin flags (``--longitude``, ``--grid``, ...) place either
on the map; for a recording they change where the outputs are drawn, not the navigation.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from pydantic import ValidationError

from daq.cli.options import OptionError, _messages, nav_fields
from daq.cli.replay import add_table_arguments, placed

#: the export's default sample rate, Hz: a point every 14 cm at walking pace, and a
#: day's survey in a file GIS opens at once (0: every sample)
DEFAULT_RATE_HZ = 10.0


def _rate(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not (v >= 0 and v < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: a rate in Hz >= 0 (0: every sample)")
    return v


def add_source_arguments(p: argparse.ArgumentParser) -> None:
    """SOURCE and what navigating a file of samples needs (``export``, ``report``)."""
    p.add_argument(
        "source",
        help="a recording directory of `insd run`, or a table of samples (CSV, .parquet, .arrow)",
    )
    p.add_argument(
        "--rate",
        type=_rate,
        default=DEFAULT_RATE_HZ,
        metavar="HZ",
        help=f"samples a second kept (default: {DEFAULT_RATE_HZ:g}; 0: every one)",
    )
    add_table_arguments(p)


def register(sub) -> None:
    from daq.outputs.export import FORMATS

    p = sub.add_parser(
        "export",
        help="a survey's trajectory as GeoJSON, GPX, KML or CSV",
        description="Write the post-processed trajectory of a recording or a CSV of samples "
        "(every segment corrected and smoothed), its stops and known points. The columns "
        "and fields are in docs/outputs.md.",
    )
    add_source_arguments(p)
    p.add_argument("--format", choices=FORMATS, help="default: from the --out suffix")
    p.add_argument("--out", required=True, metavar="FILE", help="the file to write")
    p.set_defaults(func=main)


def load_track(args: argparse.Namespace, command: str):
    """The Track of ``args.source``; OptionError (exit 2) for what cannot be read."""
    from daq.post.trajectory import track_from_file
    from daq.record.tables import TableError
    from ins.marks import MarkError

    rate = args.rate or None
    src = args.source
    try:
        if os.path.isdir(src):
            return _recording_track(args, src, rate)
        if not os.path.exists(src):
            raise OptionError(f"{src}: no such file or directory")
        nav, points = placed(args)
        return track_from_file(src, nav, args.marks == "auto", points, rate, name=Path(src).name)
    except (TableError, MarkError, ValueError) as e:
        if isinstance(e, OptionError):
            raise
        text = str(e)  # a table's errors name the file already
        raise OptionError(text if text.startswith(f"{src}:") else f"{src}: {text}") from None
    except OSError as e:
        raise OptionError(f"{src}: {e.strerror or e}") from None


def _recording_track(args, src: str, rate):
    from daq.post.playback import ReplayMismatch, find_recordings
    from daq.post.trajectory import geo_origin, track_from_recording

    dirs = find_recordings(src)
    if not dirs:
        raise OptionError(f"{src}: no recording here (no stream.rec)")
    if len(dirs) > 1:
        names = ", ".join(d.name for d in dirs[:3]) + (", ..." if len(dirs) > 3 else "")
        raise OptionError(f"{src} holds {len(dirs)} surveys: name one ({names})")
    given = nav_fields(args)
    place = given.pop("origin", {})
    if given:
        # as insd replay: navigated again with them over the recording's config
        print(
            f"insd export: navigating with {', '.join(sorted(given))} over the recording's "
            "config: the positions are not the live ones",
            file=sys.stderr,
        )
    try:
        track = track_from_recording(dirs[0], rate, given)
    except ReplayMismatch as e:
        raise OptionError(f"{dirs[0]}: {e}") from None
    except ValueError as e:  # the flags make no valid config with the recording's
        raise OptionError(f"{dirs[0]}: {e}") from None
    if place:
        from daq.outputs.geodesy import Origin

        recorded = (
            track.origin.model_dump(include=track.origin.model_fields_set)
            if track.origin is not None
            else {}
        )
        try:
            origin = Origin.model_validate(recorded | place)
        except ValidationError as e:
            raise OptionError(_messages(e, "--")) from None
        track.origin = geo_origin(origin)
    return track


def main(args: argparse.Namespace) -> int:
    from daq.outputs.export import SUFFIX, ExportError, require, write

    fmt = args.format
    if fmt is None:
        by_suffix = {v: k for k, v in SUFFIX.items()} | {".json": "geojson"}
        fmt = by_suffix.get(Path(args.out).suffix.lower())
        if fmt is None:
            raise OptionError(
                f"--format: not given, and {args.out!r} has no suffix that names "
                f"one ({', '.join(SUFFIX.values())})"
            )
    require(fmt, f"--format {fmt}")  # before the navigation: MissingExtra, exit 2
    track = load_track(args, "export")
    try:
        path = write(track, fmt, args.out)
    except ExportError as e:
        hint = " (place it with --latitude and --longitude)" if track.origin is None else ""
        print(f"insd export: {e}{hint}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"insd export: {args.out}: {e.strerror or e}", file=sys.stderr)
        return 2
    for p in track.meta.get("problems", []):
        print(f"warning: {p}", file=sys.stderr)
    print(
        f"{path}: {fmt}, {len(track)} samples, {len(track.stops)} stops, "
        f"{len(track.known_points)} known points"
    )
    return 0
