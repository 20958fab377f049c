"""``insd bench``: prints how fast this machine runs the pipeline (``daq.benchmarks``,
``daq.bench_daemon``)."""

from __future__ import annotations

import argparse
import json
import sys

from daq.benchmarks import RATE, bench_nav, bench_smoother, smoother_batches


def register(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="measure throughput (mechanization, decoders, daemon)",
        description="Print samples per second of the navigator (batches of 1, 50 and "
        "100,000), decoder frames per second, and with 'daemon' the live daemon's cost.",
    )
    p.add_argument(
        "what",
        nargs="*",
        default=["nav", "decoders"],
        help="any of: nav, decoders, daemon (default: nav decoders); or soak alone",
    )
    p.add_argument("--hours", type=float, default=1.0, help="soak: how long (0.01 = 36 s)")
    p.add_argument("--laps", type=int, default=8, help="laps of the paper route to navigate")
    p.add_argument("--seconds", type=float, default=60.0, help="daemon benchmark duration")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    if "soak" in args.what:  # hours of the daemon: RSS and CPU drift (daq.soak)
        from daq import soak

        return soak.main(args.hours, args.json)
    report: dict = {}
    if "nav" in args.what:
        report["nav"] = bench_nav(args.laps)
        report["smoother"] = bench_smoother(args.laps)
        report["smoother_daemon"] = smoother_batches(1)
    if "decoders" in args.what:
        try:
            from hal import bench as hal_bench
        except ImportError:
            report["decoders"] = "not available"
        else:
            report["decoders"] = hal_bench.run_bench()
    if "daemon" in args.what:
        from daq import bench_daemon

        report["daemon"] = bench_daemon.run(seconds=args.seconds)
    if args.json:
        json.dump(report, sys.stdout, indent=1)
        print()
        return 0
    if "nav" in report:
        r = report["nav"]
        print(f"navigator, stop-and-go on {r['survey_minutes']:.0f} min of the paper route:")
        for b in (100_000, 50, 1):
            x = r[f"batch_{b}"]
            print(
                f"  batches of {b:>6}: {x['samples_per_s']:>12,.0f} samples/s "
                f"({x['x_realtime']:,.0f}x real time; first quarter {x['first_quarter']:,.0f}, "
                f"last {x['last_quarter']:,.0f})"
            )
    if "smoother" in report:
        x = report["smoother"]
        print(
            f"filter + smoother (strategy smoother), batches of 100000: "
            f"{x['samples_per_s']:>12,.0f} samples/s ({x['samples_per_s'] / RATE:,.0f}x real time)"
        )
    if "smoother_daemon" in report:
        x = report["smoother_daemon"]
        print(
            f"filter + smoother in the daemon's batches of 20: "
            f"{x['samples_per_s']:,.0f} samples/s, {x['cpu_percent_at_500hz']:.1f} % of a core "
            f"at 500 Hz"
        )
    for key in ("decoders", "daemon"):
        if key in report:
            print(f"{key}: {json.dumps(report[key], indent=1)}")
    return 0
