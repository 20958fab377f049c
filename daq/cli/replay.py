"""``insd replay``: navigate recorded or external data.

A CSV file (header ``t,ax,ay,az,gx,gy,gz`` with optional ``mark`` and truth
columns ``x_true,y_true,z_true``; see README) is processed as a survey. A directory
is a recording of ``insd run`` and is replayed exactly (daq.post.playback).
"""

from __future__ import annotations

import argparse
import os
import sys

from daq.cli.options import OptionError, add_nav_arguments, nav_config, nav_fields
from daq.post.postprocess import navigate_file
from daq.record.tables import TableError, table_format
from ins.marks import MarkError
from ins.navigator import fatal_problem


def _known_points_file(path: str) -> dict:
    """--known-points: read and checked at the parser (a file that cannot be read is an
    error, not ignored)."""
    from daq.config import ConfigError, load_known_points

    try:
        return load_known_points(path, "--known-points")
    except ConfigError as e:
        raise argparse.ArgumentTypeError(str(e).removeprefix("--known-points: ")) from None


def placed(args: argparse.Namespace):
    """The navigation the flags ask for and the control points, placed: ``--point NAME``
    takes the start point from a geodetic known point of ``--known-points``, and the
    geodetic points get their fixed-frame coordinates from the origin. OptionError (exit
    2) naming the flag when that cannot be done."""
    nav = nav_config(args)
    points = args.known_points
    if nav.origin.point is None and not points:
        return nav, points
    # the daemon's configuration (31 ms of imports) only where there are points
    from daq.config import ConfigError, localize_points, place_origin
    from daq.outputs.geodesy import Origin

    try:
        if nav.origin.point is not None:
            if points is None:
                raise ConfigError(
                    f"--point: {nav.origin.point!r} names a known point: give "
                    "--known-points FILE.toml"
                )
            nav = nav.replace(
                origin=place_origin(
                    Origin.model_validate(
                        nav.origin.model_dump(include=nav.origin.model_fields_set)
                    ),
                    points,
                    "--point",
                )
            )
        if points:
            points = localize_points(points, nav.origin, "--known-points")
    except ConfigError as e:
        raise OptionError(str(e)) from None
    return nav, points


def register(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="navigate a CSV of samples, or replay a recording directory",
        description="Process external data (CSV) or replay a recording made by `insd run`.",
    )
    p.add_argument(
        "path", help="a table of samples (CSV, .parquet, .arrow), or a recording directory"
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write the trajectory, every sample, "
        "in the columns of `insd export --format csv` (docs/outputs.md); Parquet "
        "or Arrow IPC by the suffix (.parquet, .arrow)",
    )
    p.add_argument(
        "--live-out",
        metavar="FILE",
        help="write the trajectory as the daemon "
        "publishes it live (every sample's state as it came, before any "
        "smoothing), in --out's columns: the real-time and post-processed "
        "figures on one file",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary as JSON: one "
        "object on one line, a table's and a recording's alike (a line a survey "
        "of a directory), each with samples, segments, end_estimate and problems "
        "(docs/outputs.md)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="a recording: exit 2 on a damaged record rather than skip it with "
        "a warning (a cut-off tail is no damage)",
    )
    add_table_arguments(p)
    g = p.add_argument_group("GNSS (a table of samples; a recording has its own fixes)")
    g.add_argument(
        "--gnss",
        metavar="FIXES",
        help="fixes: a CSV (t on the IMU file's "
        "timebase, or utc; lat, lon deg WGS84, h m ellipsoidal; optional "
        "sigma_h, sigma_v, vn, ve, vd), an NMEA log or a GPX track; without an "
        "origin the first fix is it",
    )
    g.add_argument(
        "--gnss-utc0",
        metavar="UTC",
        type=_utc,
        help="the UTC of the IMU file's t = 0 (Unix s or ISO 8601), for fixes given by UTC only",
    )
    g.add_argument(
        "--gnss-lever-arm",
        metavar=("X", "Y", "Z"),
        nargs=3,
        type=float,
        default=(0.0, 0.0, 0.0),
        help="the antenna in the body frame, m (x forward, y left, z up; default 0 0 0)",
    )
    g.add_argument(
        "--gnss-sigma-floor",
        metavar="M",
        type=float,
        default=0.01,
        help="the least 1-sigma a fix is taken at, m (default 0.01)",
    )
    p.set_defaults(func=main)


def _utc(text: str) -> float:
    from daq.post.gnssfile import parse_utc

    try:
        return parse_utc(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: Unix s or ISO 8601 UTC") from None


def gnss_navigation(args, nav):
    """--gnss: the fixes (``daq.post.gnssfile``) and the navigation, its origin the first
    fix when none is given (so the Earth model's latitude is the survey's too)."""
    from daq.post.gnssfile import FileFixes, read_fixes
    from hal.gnss.config import GnssConfig

    fixes, notes = read_fixes(args.gnss, args.gnss_utc0)
    if not fixes:
        raise ValueError(f"{args.gnss}: no fix in it")
    if not nav.origin.geodetic:
        f = fixes[0]
        origin = nav.origin.model_copy(
            update={"latitude": f.lat, "longitude": f.lon, "height": f.h if f.h == f.h else 0.0}
        )
        nav = nav.replace(origin=origin)
        notes.append(
            f"origin: the first fix, {f.lat:.9f} {f.lon:.9f} h {origin.height:.3f} m "
            f"(t={f.t:.3f} s)"
        )
    cfg = GnssConfig(lever_arm=tuple(args.gnss_lever_arm), sigma_floor=args.gnss_sigma_floor)
    return FileFixes(fixes, cfg, nav.origin), nav, notes


def add_table_arguments(p: argparse.ArgumentParser) -> None:
    """What navigating a table of samples takes (``replay``, ``export``, ``report``):
    where its stops come from, the control points, the navigation flags."""
    p.add_argument(
        "--marks",
        choices=("file", "auto"),
        default="file",
        help="stops from the table's mark column, or found in the data",
    )
    p.add_argument(
        "--known-points",
        metavar="FILE.toml",
        type=_known_points_file,
        help="control points; the table's 'point' column names the one a stop stands on",
    )
    add_nav_arguments(p, triads=True)


def main(args: argparse.Namespace) -> int:
    for flag, path in (("--out", args.out), ("--live-out", args.live_out)):
        if path:  # before the navigation: MissingExtra (exit 2) when it cannot be written
            from daq.outputs.export import require

            require(table_format(path), f"{flag} {path}")
    if os.path.isdir(args.path):
        if args.gnss:
            print(
                "insd replay: --gnss is for a table of samples: a recording replays the "
                "fixes it recorded",
                file=sys.stderr,
            )
            return 2
        return replay_recordings(args)
    if args.strict:
        print("insd replay: --strict is for a recording directory, not a CSV", file=sys.stderr)
        return 2
    auto = args.marks == "auto"
    nav, points = placed(args)
    gnss, notes = None, []
    if args.gnss:
        try:
            gnss, nav, notes = gnss_navigation(args, nav)
        except (OSError, ValueError) as exc:
            print(f"insd replay: {exc}", file=sys.stderr)
            return 2
    outs = []  # (side file, the name asked for)
    sinks = []
    if args.out or args.live_out:
        from daq.outputs.export import TrackWriter
        from daq.post.trajectory import LiveTrackFileSink, TrackFileSink, geo_origin

        # written as the survey is navigated, to a side file renamed at the end: a
        # replay that fails leaves no half a trajectory under the name asked for
        for path, sink in ((args.out, TrackFileSink), (args.live_out, LiveTrackFileSink)):
            if path:
                outs.append((f"{path}.partial", path))
                writer = TrackWriter(table_format(path), outs[-1][0])
                sinks.append(sink(writer, geo_origin(nav.origin)))
    partial = [a for a, _ in outs]
    try:
        try:
            out, reader = navigate_file(
                args.path, nav, auto, points, sinks, aids=gnss.aids() if gnss else ()
            )
        finally:
            for s in sinks:
                s.writer.close()
    except (OSError, TableError, MarkError, ValueError) as exc:
        discard(partial)
        print(f"insd replay: {exc}", file=sys.stderr)
        return 2
    if gnss is not None:
        out["gnss"] = gnss.counts
    fatal = fatal_problem(out["problems"])
    if fatal:
        # positions from too short a standstill, or none at all: an error, not a survey
        discard(partial)
        print(f"insd replay: {fatal}", file=sys.stderr)
        return 2
    for side, path in outs:
        try:
            os.replace(side, path)
        except OSError as exc:
            discard(partial)
            print(f"insd replay: {path}: {exc.strerror or exc}", file=sys.stderr)
            return 2
    out["problems"] = notes + reader.notes + out["problems"]
    if args.json:
        from daq.strictjson import dumps

        sys.stdout.write(dumps(out) + "\n")
    else:
        e = out["end_estimate"]
        line = (
            f"{out['samples']} samples, {out['segments']} segments, end at "
            f"N {e[0]:.3f} W {e[1]:.3f} Z {e[2]:.3f} m"
        )
        if "eps_h" in out:
            line += f", eps_h {out['eps_h']:.3f} m, eps_v {out['eps_v']:.3f} m"
        if "gnss" in out:
            g = out["gnss"]
            line += (
                f"; GNSS {g['fixes']} fixes, {g['used']} used, {g['gated']} gated, "
                f"{g['not_used']} not used by this strategy"
            )
        print(line)
    for p in out["problems"]:
        print(f"warning: {p}", file=sys.stderr)
    return 0


def discard(paths) -> None:
    """Remove the output files ``paths`` (a path or several) of a run that failed: a
    partial output is never left to pass for a whole one."""
    for path in [paths] if isinstance(paths, str) else paths or ():
        try:
            os.unlink(path)
        except FileNotFoundError:
            pass


def replay_recordings(args: argparse.Namespace) -> int:
    """``insd replay DIR [--json] [--out FILE.csv] [--strict]``: 0; 2 for a recording that
    cannot be replayed, or, with ``--strict``, one with damaged records (without it they
    are skipped, counted and warned of)."""
    from daq.post.playback import ReplayMismatch, find_recordings, summarize
    from daq.post.trajectory import LiveTrackBuilder, TrackBuilder, recording_track
    from daq.record.recorder import RecordingError

    path = args.path
    dirs = find_recordings(path)
    if not dirs:
        print(f"insd replay: {path}: no recording (no stream.rec)", file=sys.stderr)
        return 2
    out, live = args.out, args.live_out
    if (out or live) and len(dirs) > 1:
        names = ", ".join(d.name for d in dirs[:3]) + (", ..." if len(dirs) > 3 else "")
        print(
            f"insd replay: {path} holds {len(dirs)} surveys; --out writes one: name its "
            f"directory ({names})",
            file=sys.stderr,
        )
        return 2
    nav = nav_fields(args)
    if nav:
        print(
            f"insd replay: navigating with {', '.join(sorted(nav))} over the recording's "
            "config: the messages are not the live ones",
            file=sys.stderr,
        )
    results = []
    strict = args.strict
    for d in dirs:
        builder = TrackBuilder() if out else None
        live_builder = LiveTrackBuilder() if live else None
        observers = [b for b in (builder, live_builder) if b is not None]
        try:
            results.append(summarize(d, observers, strict, navigation=nav))
            from daq.outputs.export import write

            for b, path in ((builder, out), (live_builder, live)):
                if b is not None:
                    write(recording_track(b, results[-1]["_setup"], d), table_format(path), path)
        except RecordingError as e:  # names the file itself
            print(f"insd replay: {e}", file=sys.stderr)
            return 2
        except (OSError, ValueError, ReplayMismatch) as e:
            print(f"insd replay: {d}: {e}", file=sys.stderr)
            return 2
    for r in results:
        fatal = fatal_problem(r["problems"])
        if fatal:
            # positions from too short a standstill, or none at all: an error, not a survey
            print(f"insd replay: {r['recording']}: {fatal}", file=sys.stderr)
            return 2
    for r in results:
        r.pop("_pos"), r.pop("_setup")
        for w in r["warnings"]:
            print(f"insd replay: warning: {w}", file=sys.stderr)
    if args.json:  # as a table's: one object on one line, a line a survey
        from daq.strictjson import dumps

        for r in results:
            print(dumps(r))
    else:
        for r in results:
            e = r["end"] or {}
            print(
                f"{r['recording']}: {r['pos_messages']} positions, {r['segments']} segments, "
                f"{r['marks']} marks ({r['marks_rejected']} rejected); end N "
                f"{e.get('northing', 0):.3f} W {e.get('westing', 0):.3f} "
                f"Z {e.get('elevation', 0):.3f} m"
            )
    return 0
