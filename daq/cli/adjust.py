"""``insd adjust``: a survey adjusted as a whole on its known points (daq.post.adjust)."""

from __future__ import annotations

import argparse
import os
import sys

from daq.cli.replay import add_table_arguments, discard, gnss_navigation, placed
from daq.record.tables import TableError, table_format
from ins.config import Strategy
from ins.marks import MarkError
from ins.navigator import fatal_problem


def register(sub) -> None:
    p = sub.add_parser(
        "adjust",
        help="adjust a survey as a whole on its known points: the stops' coordinates and "
        "the closures",
        description="Navigate a table of samples with the smoother keeping every traverse "
        "between known points, so each closure is spread over the whole traverse; write "
        "the adjusted trajectory, the table of stops and the closure report.",
    )
    p.add_argument(
        "path",
        help="a table of samples (CSV, .parquet, .arrow) with marks and "
        "a 'point' column naming the known points stood on, or a recording "
        "directory of one survey (its known points as the crew gave them)",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="the adjusted trajectory, every sample, in the columns of `insd export --format csv`",
    )
    p.add_argument(
        "--stops",
        metavar="FILE.csv",
        help="the table of stops: their adjusted "
        "coordinates and 1-sigma (m), the point stood on, and with truth the "
        "errors",
    )
    p.add_argument(
        "--json",
        action="store_true",
        help="print the summary, the stops' figures and the closure report as JSON",
    )
    p.add_argument(
        "--in-memory",
        action="store_true",
        help="keep the traverse's records (the smoother's epochs, the samples held for the "
        "closure) in memory, not in files of a temporary directory ($TMPDIR): faster by a "
        "little, about 1.3 GB an hour of traverse",
    )
    add_table_arguments(p)
    p.add_argument("--gnss", metavar="FIXES", help="fixes as for `insd replay --gnss`")
    p.set_defaults(func=main, gnss_utc0=None, gnss_lever_arm=(0.0, 0.0, 0.0), gnss_sigma_floor=0.01)


def main(args: argparse.Namespace) -> int:
    from daq.post.adjust import StopsSink, adjust_config, records, write_stops
    from daq.post.postprocess import navigate_file

    if os.path.isdir(args.path):
        return _recording(args)
    if args.out:
        from daq.outputs.export import require

        require(table_format(args.out), f"--out {args.out}")
    nav, points = placed(args)
    if nav.strategy != Strategy.SMOOTHER:
        print(
            f"insd adjust: the adjustment is the smoother's (not --strategy {nav.strategy.value})",
            file=sys.stderr,
        )
        return 2
    nav = adjust_config(nav)
    gnss, notes = None, []
    if args.gnss:
        try:
            gnss, nav, notes = gnss_navigation(args, nav)
        except (OSError, ValueError) as exc:
            print(f"insd adjust: {exc}", file=sys.stderr)
            return 2
    stops = StopsSink(points)
    sinks = [stops]
    partial = []
    if args.out:
        from daq.outputs.export import TrackWriter
        from daq.post.trajectory import TrackFileSink, geo_origin

        partial.append(f"{args.out}.partial")
        sinks.append(
            TrackFileSink(TrackWriter(table_format(args.out), partial[0]), geo_origin(nav.origin))
        )
    try:
        try:
            with records(args.in_memory) as store:
                out, reader = navigate_file(
                    args.path,
                    nav,
                    args.marks == "auto",
                    points,
                    sinks,
                    aids=gnss.aids() if gnss else (),
                    loops=True,
                    store=store,
                )
        finally:
            for s in sinks[1:]:
                s.writer.close()
    except (OSError, TableError, MarkError, ValueError) as exc:
        discard(partial)
        print(f"insd adjust: {exc}", file=sys.stderr)
        return 2
    fatal = fatal_problem(out["problems"])
    if fatal:
        discard(partial)
        print(f"insd adjust: {fatal}", file=sys.stderr)
        return 2
    try:
        if partial:
            os.replace(partial[0], args.out)
        if args.stops:
            write_stops(args.stops, stops.stops)
    except OSError as exc:
        discard(partial)
        print(f"insd adjust: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    out["problems"] = notes + reader.notes + stops.problems() + out["problems"]
    out["adjustment"] = stops.summary()
    return _report(out, args.json)


def _report(out: dict, as_json: bool) -> int:
    if as_json:
        from daq.strictjson import dumps

        sys.stdout.write(dumps(out) + "\n")
    else:
        a = out["adjustment"]
        print(
            f"{a['stops']} stops, {len(a['closures'])} known points"
            + (
                f"; at the stops, horizontal error max {a['stops_max_h']:.3f} m, median "
                f"{a['stops_median_h']:.3f} m"
                if "stops_max_h" in a
                else ""
            )
        )
        for c in a["closures"]:
            print(
                f"  {c['name']}: misclosure {c['misclosure_h']:.3f} m horizontally, "
                f"{c['misclosure_v']:+.3f} m vertically (chi-square {c['test']:.1f}, bound "
                f"{c['bound']:g}); residual after {c['residual_h']:.3f} / "
                f"{c['residual_v']:+.3f} m"
            )
    for p in out["problems"]:
        print(f"warning: {p}", file=sys.stderr)
    return 0


def _recording(args: argparse.Namespace) -> int:
    """``insd adjust DIR``: one recorded survey, replayed with the whole traverse kept."""
    from daq.cli.options import given_fields
    from daq.post.adjust import adjust_recording, write_stops
    from daq.post.playback import ReplayMismatch, find_recordings
    from daq.record.recorder import RecordingError
    from ins.config import NavConfig

    dirs = find_recordings(args.path)
    if len(dirs) != 1:
        print(
            f"insd adjust: {args.path}: "
            + (
                f"holds {len(dirs)} surveys: name one's directory"
                if dirs
                else "no recording (no stream.rec)"
            ),
            file=sys.stderr,
        )
        return 2
    if args.gnss or args.known_points:
        print(
            "insd adjust: a recording adjusts on the known points and fixes it recorded "
            "(--known-points and --gnss are for a table)",
            file=sys.stderr,
        )
        return 2
    nav = given_fields(NavConfig, args)
    try:
        out, track, sink = adjust_recording(dirs[0], nav)
    except RecordingError as e:
        print(f"insd adjust: {e}", file=sys.stderr)
        return 2
    except (OSError, ValueError, ReplayMismatch) as e:
        print(f"insd adjust: {dirs[0]}: {e}", file=sys.stderr)
        return 2
    fatal = fatal_problem(out["problems"])
    if fatal:
        print(f"insd adjust: {dirs[0].name}: {fatal}", file=sys.stderr)
        return 2
    try:
        if args.out:
            from daq.outputs.export import write

            write(track, table_format(args.out), args.out)
        if args.stops:
            write_stops(args.stops, sink.stops)
    except OSError as exc:
        print(f"insd adjust: {exc.filename or ''}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    out.pop("_pos"), out.pop("_setup")
    out["problems"] = sink.problems() + out["problems"]
    out["adjustment"] = sink.summary()
    return _report(out, args.json)
