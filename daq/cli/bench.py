"""``insd bench``: how fast this machine runs the pipeline (``daq.bench.benchmarks``,
``daq.bench.daemon``), as a table, or ``--json`` for machines."""

from __future__ import annotations

import argparse
import json
import sys
import tempfile

from daq.bench.benchmarks import RATE, bench_files, bench_nav, bench_smoother, smoother_batches

WHAT = ("nav", "decoders", "files", "day", "adjust", "publish", "daemon", "soak")
DEFAULT_WHAT = ("nav", "decoders")


def _what(word: str) -> str:
    if word not in WHAT:
        raise argparse.ArgumentTypeError(f"{word!r}: not one of {', '.join(WHAT)}")
    return word


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="measure throughput and memory (navigator, decoders, files, publish, daemon)",
        description="Print samples per second of the navigator (batches of 1, 50 and "
        "100,000), decoder frames per second, the readers' and replay's time per million "
        "samples with replay's peak memory ('files'), a long survey simulated, replayed and "
        "exported with each one's peak memory ('day', --route; minutes), insd adjust of a "
        "traverse closed only at its ends: its time against the survey's and its peak "
        "memory ('adjust', --route, --hours), the navigator "
        "loop's CPU per wake-up and per message ('publish'), and with 'daemon' the live "
        "daemon's cost. A table; --json for machines.",
    )
    # no ``choices``: with nargs="*" argparse checks a list default against them as one
    # value and refuses the bare command (Python 3.11); each word is checked by _what
    p.add_argument(
        "what",
        nargs="*",
        type=_what,
        default=list(DEFAULT_WHAT),
        metavar="WHAT",
        help=f"any of: {', '.join(WHAT[:-1])} (default: "
        f"{' '.join(DEFAULT_WHAT)}); or soak alone (--hours)",
    )
    p.add_argument(
        "--hours",
        type=float,
        default=None,
        help="soak: how long, h (0.01 = 36 s; default: 1); adjust: the route's first H "
        "hours, to the stay after them (default: all of it)",
    )
    p.add_argument(
        "--in-memory",
        action="store_true",
        help="adjust: once more with insd adjust --in-memory (the records in memory)",
    )
    p.add_argument(
        "--laps", type=int, default=8, help="laps of the paper route to navigate (default: 8)"
    )
    p.add_argument(
        "--csv",
        default=None,
        metavar="FILE.csv",
        help="files: time this CSV of samples (a survey of yours) instead of "
        "--laps of the paper route",
    )
    p.add_argument(
        "--route",
        default="day8",
        metavar="NAME|FILE.toml",
        help="day, adjust: the survey's route (default: day8, an eight-hour day)",
    )
    p.add_argument(
        "--seconds", type=float, default=60.0, help="daemon benchmark duration, s (default: 60)"
    )
    p.add_argument(
        "--web",
        choices=("off", "on", "page"),
        default="on",
        help="daemon: the live page beside it, off, its server as shipped (on, "
        "the default), or the server and one page open (page)",
    )
    p.add_argument(
        "--gnss",
        choices=("off", "nmea", "gpsd"),
        default="off",
        help="daemon: the survey's simulated GNSS receiver beside it, its NMEA on a "
        "pty read by the daemon (nmea) or by a gpsd the daemon reads (gpsd; gpsd "
        "installed); default: off",
    )
    p.add_argument(
        "--gnss-rate",
        type=float,
        default=1.0,
        metavar="HZ",
        help="daemon: the receiver's fixes a second, 1 .. 10 (default: 1)",
    )
    p.add_argument(
        "--busy",
        type=int,
        default=0,
        metavar="N",
        help="daemon: N processes spinning a core each meanwhile (default: 0)",
    )
    p.add_argument(
        "--nice",
        type=int,
        default=0,
        metavar="N",
        help="daemon: run it at this nice, as the unit's Nice= does (below 0 "
        "needs root; default: 0)",
    )
    p.add_argument(
        "--rt",
        type=int,
        default=0,
        metavar="N",
        help="daemon: run it at SCHED_FIFO priority N, as the unit's "
        "CPUSchedulingPolicy=fifo and CPUSchedulingPriority=N do, and the "
        "reading subscriber too (root or CAP_SYS_NICE; default: 0, normal)",
    )
    p.add_argument(
        "--subscriber-rt",
        type=int,
        default=None,
        metavar="N",
        help="daemon: the reading subscriber at SCHED_FIFO priority N apart "
        "from the daemon (default: --rt's; 0: normal, its own wait for a "
        "core measured)",
    )
    p.add_argument("--json", action="store_true", help="print the figures as JSON")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    if "daemon" in args.what:  # its options before any other benchmark runs
        from daq.bench import daemon as bench_daemon
        from daq.cli.options import OptionError

        try:
            bench_daemon.check(
                args.web, args.nice, args.rt, args.subscriber_rt, args.gnss, args.gnss_rate
            )
        except ValueError as e:
            raise OptionError(str(e)) from None
    if "soak" in args.what:  # hours of the daemon: RSS and CPU drift (daq.bench.soak)
        from daq.bench import soak

        return soak.main(1.0 if args.hours is None else args.hours, args.json)
    report: dict = {}
    if "nav" in args.what:
        report["nav"] = bench_nav(args.laps)
        report["smoother"] = bench_smoother(args.laps)
        report["smoother_daemon"] = smoother_batches(1)
    if "decoders" in args.what:
        from hal import bench as hal_bench

        report["decoders"] = hal_bench.run_bench()
    if "files" in args.what:
        with tempfile.TemporaryDirectory(prefix="insd-bench-") as tmp:
            report["files"] = bench_files(args.laps, tmp, args.csv)
    if "day" in args.what:
        from daq.bench.benchmarks import bench_day

        with tempfile.TemporaryDirectory(prefix="insd-bench-") as tmp:
            report["day"] = bench_day(args.route, tmp)
    if "adjust" in args.what:
        from daq.bench.adjust import bench_adjust

        with tempfile.TemporaryDirectory(prefix="insd-bench-") as tmp:
            report["adjust"] = bench_adjust(args.route, args.hours, tmp, args.in_memory)
    if "publish" in args.what:
        from daq.bench import publish as bench_publish

        report["publish"] = bench_publish.run()
    if "daemon" in args.what:
        from daq.bench import daemon as bench_daemon

        report["daemon"] = bench_daemon.run(
            seconds=args.seconds,
            web=args.web,
            busy=args.busy,
            nice=args.nice,
            rt=args.rt,
            subscriber_rt=args.subscriber_rt,
            gnss=args.gnss,
            gnss_rate=args.gnss_rate,
        )
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        print()
    else:
        print_table(rows(report))
    return 0


def rows(report: dict) -> list[tuple[str, str, str, str]]:
    """(what, figure, unit, note) for each figure of ``report``."""
    out = []

    def add(what, value, unit, note="", fmt="{:,.0f}"):
        out.append((what, "-" if value is None else fmt.format(value), unit, note))

    if "nav" in report:
        r = report["nav"]
        for b in (100_000, 50, 1):
            x = r[f"batch_{b}"]
            add(
                f"navigator stop-and-go, batches of {b:,}",
                x["samples_per_s"],
                "samples/s",
                f"{x['x_realtime']:,.0f}x real time",
            )
    if "smoother" in report:
        x = report["smoother"]["samples_per_s"]
        add("filter + smoother, batches of 100,000", x, "samples/s", f"{x / RATE:,.0f}x real time")
    if "smoother_daemon" in report:
        x = report["smoother_daemon"]
        add(
            f"filter + smoother, the daemon's batches of {x['batch']}",
            x["samples_per_s"],
            "samples/s",
            f"{x['cpu_percent_at_500hz']:.1f} % of a core at {RATE:g} Hz",
        )
    for name, x in report.get("decoders", {}).items():
        add(
            f"decoder {name}",
            x["frames_per_s"],
            "frames/s",
            f"{x['frames_per_s'] / RATE:,.0f}x real time",
        )
    if "files" in report:
        f = report["files"]
        for name, s in f["read_seconds_per_million"].items():
            add(f"read {name}", s, "s per 1M samples", "", "{:.2f}")
        for strategy, x in f["replay"].items():
            target = f["targets"]["x_pandas"][strategy]
            ratio = (
                ""
                if x["x_pandas"] is None
                else f"{x['x_pandas']:.1f}x pandas' read (target {target:g}x)"
            )
            add(
                f"replay CSV, {strategy}",
                x["seconds_per_million"],
                "s per 1M samples",
                ratio,
                "{:.2f}",
            )
            add(
                f"replay CSV, {strategy}: peak memory",
                x["peak_rss_mb"],
                "MB",
                f"{f['samples']:,} samples of {f['csv'] or 'the paper route'} (target "
                f"{f['targets']['replay_peak_rss_mb']} MB on any survey)",
                "{:.0f}",
            )
    if "day" in report:
        d = report["day"]
        bound = d["targets"]["replay_peak_rss_mb"]
        for name, x in d["runs"].items():
            add(f"{d['hours']:.1f} h survey: {name}", x["seconds"], "s", "", "{:.0f}")
            note = f"target {bound} MB" if not name.startswith("simulate") else ""
            add(
                f"{d['hours']:.1f} h survey: {name}, peak memory",
                x["peak_rss_mb"],
                "MB",
                note,
                "{:.0f}",
            )
    if "adjust" in report:
        d = report["adjust"]
        t = d["targets"]
        what = f"adjust {d['hours']:.2f} h ({d['samples']:,} samples)"
        for name, x in d["runs"].items():
            add(
                f"{what}, records in {name}",
                x["seconds"],
                "s",
                f"{x['x_duration']:.4f} of the survey's duration (target {t['x_duration']:g})",
                "{:.1f}",
            )
            add(
                f"{what}, records in {name}: peak memory",
                x["peak_rss_mb"],
                "MB",
                f"VmHWM (target {t['peak_rss_mb']}); anonymous {x['peak_anon_mb']:.0f}, "
                f"file-backed {x['peak_file_mb']:.0f}",
                "{:.0f}",
            )
    if "publish" in report:
        x = report["publish"]
        add(
            "loop wake-up: pipeline feed",
            x["block_us"],
            "us",
            f"{x['block_frames']} frames; "
            f"{x['cpu_percent']:.2f} % of a core at {x['wakeups_hz']:g} a second (warm)",
            "{:.0f}",
        )
        for key, what in (
            ("navigator_us", "navigator"),
            ("publish_us", "pos messages"),
            ("nmea_us", "NMEA feed"),
        ):
            add(f"loop wake-up: {what}", x[key], "us", "", "{:.0f}")
        add(
            "pos message",
            x["pos_message_us"],
            "us",
            f"of which ZeroMQ send {x['send_us']:.0f}",
            "{:.1f}",
        )
        add("NMEA fix", x["nmea_fix_us"], "us", "five sentences", "{:.0f}")
    if "daemon" in report:
        d = report["daemon"]
        t = d.get("targets", {})
        load = f"; {d['busy']} busy processes beside it" if d.get("busy") else ""
        load += f"; the daemon at nice {d['nice']}" if d.get("nice") else ""
        if d.get("rt") or d.get("subscriber_rt"):
            load += f"; the daemon {d['scheduling']}, the subscriber {d['subscriber_scheduling']}"
        elif d.get("busy"):  # the figure a loaded board gives without the unit's policy
            from daq.daemon.realtime import DEFAULT_PRIORITY as P

            load += f"; normal scheduling (the unit's is fifo {P}: --rt {P})"
        add(
            "daemon CPU",
            d["cpu_percent"],
            "% of a core",
            _target(t, "cpu_percent") + load,
            "{:.1f}",
        )
        add("daemon peak memory", d["peak_rss_mb"], "MB", _target(t, "peak_rss_mb"), "{:.0f}")
        add("pos latency p50", d["latency_ms_p50"], "ms", "", "{:.2f}")
        add("pos latency p99", d["latency_ms_p99"], "ms", _target(t, "latency_ms_p99"), "{:.2f}")
        add("drops", d["drops"], "frames + pos", "with a stalled subscriber", "{:d}")
        if d.get("web_cpu_percent") is not None:
            add(
                "live page's server CPU",
                d["web_cpu_percent"],
                "% of a core",
                f"web {d['web']}",
                "{:.1f}",
            )
            add("live page's server peak memory", d["web_peak_rss_mb"], "MB", "", "{:.0f}")
        if d.get("page_updates_hz") is not None:
            add("page updates", d["page_updates_hz"], "per s", "target >= 5", "{:.1f}")
        if g := d.get("gnss"):
            add(
                "GNSS fixes received",
                g["fixes"],
                "fixes",
                f"{g['source']}, {g['quality'] or 'no fix'}; {g['fixes_in_window']} while measured",
                "{:d}",
            )
            for key in ("used", "gated", "dropped"):
                add(f"GNSS fixes {key}", g[key], "fixes", "", "{:d}")
        if d.get("gpsd_cpu_percent") is not None:
            add("gpsd CPU", d["gpsd_cpu_percent"], "% of a core", "", "{:.1f}")
            add("gpsd peak memory", d["gpsd_peak_rss_mb"], "MB", "", "{:.0f}")
    return out


def _target(targets: dict, key: str) -> str:
    return f"target <= {targets[key]:g}" if key in targets else ""


def print_table(table: list[tuple[str, str, str, str]]) -> None:
    widths = [
        max([len(r[i]) for r in table] + [len(h)])
        for i, h in enumerate(("what", "figure", "unit", ""))
    ]
    for r in [("what", "figure", "unit", "")] + table:
        print(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  {r[3]}".rstrip())
