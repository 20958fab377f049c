"""``insd simulate``: one survey of the simulated trailer, as fast as the machine can."""

from __future__ import annotations

import argparse
import sys

from daq.cli.options import add_model_arguments, add_nav_arguments, model_from_args, nav_config
from daq.post.simulation import sensors, stream_survey
from hal.sim import Scenario
from ins.config import Strategy


def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="simulate a survey of the trailer and navigate it",
        description="Simulate one survey (route, motion, sensors) and run the navigator on it.",
    )
    add_model_arguments(
        p,
        Scenario,
        title="the simulated survey (for --strategy nonstop, --interval defaults to none)",
    )
    p.add_argument(
        "--mark-error",
        type=float,
        default=0.0,
        metavar="S",
        help="shift every mark by this much (s; + late, - early; default: 0)",
    )
    p.add_argument(
        "--marks",
        choices=("button", "auto"),
        default="button",
        help="stops from the button (the simulated marks), or found in the data",
    )
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument(
        "--known-ends",
        action="store_true",
        help="start on the origin and end "
        "on a known point (the last stay, its true coordinates, 5 mm), adjusted "
        "as a whole on it: --out's corrected columns and the summary's "
        "'adjustment' (stops, closure)",
    )
    p.add_argument(
        "--out",
        metavar="FILE",
        help="write samples, marks, truth and estimate per sample: CSV, or "
        "Parquet / Arrow IPC by the suffix (.parquet, .arrow)",
    )
    g = p.add_argument_group("the simulated GNSS receiver (hal.sim.gnss)")
    g.add_argument(
        "--gnss",
        metavar="QUALITY",
        help="simulate a receiver: rtk-fixed (rtk, "
        "about 2 cm), rtk-float, dgps or gps (code, about 1.5 m); its fixes go to "
        "the navigator, and with --out beside the samples: OUT.gnss.csv (what "
        "insd replay --gnss reads) and OUT.gnss.nmea (its NMEA log, for gpsfake)",
    )
    g.add_argument(
        "--gnss-rate",
        metavar="HZ",
        type=float,
        default=1.0,
        help="fixes a second, 1..10 (default 1)",
    )
    g.add_argument(
        "--gnss-utc0",
        metavar="UTC",
        help="UTC of the survey's t = 0 (Unix s or ISO 8601; default 2024-06-01T01:00:00Z)",
    )
    g.add_argument(
        "--gnss-lever-arm",
        metavar=("X", "Y", "Z"),
        nargs=3,
        type=float,
        default=(0.0, 0.0, 0.0),
        help="the antenna in the body frame, m",
    )
    g.add_argument(
        "--gnss-outage",
        metavar="START:LENGTH",
        action="append",
        default=[],
        help="no fix from START m along the route for LENGTH m (besides the "
        "route file's [[gnss.outage]]); repeatable",
    )
    add_nav_arguments(p)
    p.set_defaults(func=main)


def _gnss_args(args) -> dict | None:
    if not args.gnss:
        return None
    from daq.cli.options import OptionError
    from daq.post.gnssfile import parse_utc
    from hal.sim.gnss import grade_name

    try:
        quality = grade_name(args.gnss)
        utc0 = None if args.gnss_utc0 is None else parse_utc(args.gnss_utc0)
        outages = []
        for o in args.gnss_outage:
            a, _, b = o.partition(":")
            outages.append((float(a), float(b)))
        if not 1.0 <= args.gnss_rate <= 10.0:
            raise ValueError(f"--gnss-rate: 1 to 10 fixes a second, not {args.gnss_rate:g}")
    except ValueError as e:
        raise OptionError(f"--gnss: {e}") from None
    return {
        "quality": quality,
        "rate_hz": args.gnss_rate,
        "utc0": utc0,
        "lever_arm": tuple(args.gnss_lever_arm),
        "outages": outages,
    }


def main(args: argparse.Namespace) -> int:
    if args.out:  # every table of samples is written through pyarrow (daq.record.tables)
        from daq.extras import need

        need("pyarrow", f"--out {args.out}")
    cfg = nav_config(args)
    extra = {}
    if cfg.strategy == Strategy.NONSTOP and "interval" not in vars(args):
        extra["interval"] = None
    scenario = model_from_args(Scenario, args, **extra)
    # made, navigated and written chunk by chunk: an eight-hour day in the memory of a
    # few minutes of it
    gnss = _gnss_args(args)
    _, _, out = stream_survey(
        cfg,
        scenario,
        mark_error=args.mark_error,
        auto_marks=args.marks == "auto",
        out=args.out,
        gnss=gnss,
        known_ends=args.known_ends,
    )
    epochs = out.pop("_gnss", None)
    out.pop("_stops", None)
    if epochs is not None and args.out:
        from hal.sim.gnss import write_fixes_csv, write_nmea_log

        stem = args.out.rsplit(".", 1)[0] if "." in args.out.rsplit("/", 1)[-1] else args.out
        out["gnss"]["files"] = [f"{stem}.gnss.csv", f"{stem}.gnss.nmea"]
        write_fixes_csv(f"{stem}.gnss.csv", epochs)
        write_nmea_log(f"{stem}.gnss.nmea", epochs)
    drawn, imu = sensors(cfg, scenario)  # the sensors simulated (--imu alone: its own)
    gyro = str(getattr(drawn.get("gyro", scenario.gyro), "name", drawn.get("gyro", scenario.gyro)))
    out.update(
        {
            "route": scenario.route,
            "speed": scenario.speed,
            "strategy": cfg.strategy.value,
            "bias_correction": cfg.bias_correction,
            "gyro": gyro,
            "imu": imu.name,
            "seed": scenario.seed,
        }
    )
    if args.json:
        from daq.strictjson import dumps

        sys.stdout.write(dumps(out) + "\n")
    else:
        print(
            f"{scenario.route}: {out['distance_m']:.1f} m in {out['duration_s']:.1f} s, "
            f"{out['strategy']}, {gyro} gyros, bias correction "
            f"{'on' if cfg.bias_correction else 'off'}, seed {scenario.seed}\n"
            f"  eps_h {out['eps_h']:.3f} m   eps_v {out['eps_v']:.3f} m   "
            f"max_h {out['max_h']:.3f} m   ({out['samples']} samples, "
            f"{out['segments']} segments)"
        )
        if "gnss" in out:
            g = out["gnss"]
            print(
                f"  GNSS {g['quality']}: {g['epochs']} epochs, {g['outage_epochs']} in "
                f"outages; {g['fixes']} fixes, {g['used']} used, {g['not_used']} not used "
                "by this strategy" + "".join(f"\n  wrote {f}" for f in g.get("files", ()))
            )
    return 0
