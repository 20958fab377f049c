"""``insd study-smoother``: the smoother against the paper's method (see
``daq.study_smoother``)."""

from __future__ import annotations

import argparse
import json
import os
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "study-smoother",
        help="compare strategy 'smoother' with the paper's stop-and-go on the simulator",
        description="Median eps_h over seeds against stop interval for the paper's ZUPT "
        "and the ESKF + RTS smoother, jittered marks with refinement, and NEES.",
    )
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--intervals", default="10,20,30,50", metavar="M,M,...")
    p.add_argument("--jitter", type=float, default=0.3, help="mark jitter, +- s (uniform)")
    p.add_argument("--out", metavar="DIR", help="write rows.json, summary.md and eps_h.png")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    from daq.study_smoother import figure, report, run_study, summarize

    intervals = tuple(float(x) for x in args.intervals.split(",") if x.strip())

    def progress(i, n):
        sys.stderr.write(f"\r{i}/{n} runs")
        sys.stderr.flush()

    rows = run_study(args.seeds, intervals, args.jitter, progress)
    sys.stderr.write("\n")
    s = summarize(rows)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        with open(os.path.join(args.out, "rows.json"), "w") as f:
            json.dump(rows, f, indent=1)
        with open(os.path.join(args.out, "summary.md"), "w") as f:
            f.write(report(s) + "\n")
        figure(s, os.path.join(args.out, "eps_h.png"))
    if args.json:
        json.dump(s, sys.stdout, indent=1, default=str)
        print()
    else:
        print(report(s))
    return 0
