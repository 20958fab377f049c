"""``insd experiment paper``: the paper's study in simulation, with its figures."""

from __future__ import annotations

import argparse
import os
import sys


def _positive_int(text: str) -> int:
    n = int(text)
    if n < 1:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 1")
    return n


def _floats(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected numbers separated by commas"
        ) from None


def register(sub) -> None:
    p = sub.add_parser(
        "experiment",
        help="run a simulation study (the paper's: 'experiment paper')",
        description="Monte Carlo simulation studies of the survey.",
    )
    exp = p.add_subparsers(dest="experiment", metavar="STUDY")
    q = exp.add_parser(
        "paper",
        help="reproduce the paper's study: speed, stop interval, bias correction, mark "
        "timing, gravity source, bias error budget",
        description="Reproduce the paper's study in simulation: writes results.csv, "
        "summary.md and PNG figures into --out.",
    )
    q.add_argument("--out", required=True, metavar="DIR", help="output directory")
    q.add_argument("--seeds", type=_positive_int, default=10, help="seeds per configuration")
    q.add_argument(
        "--jobs", type=_positive_int, default=2, help="worker processes (1: run in-process)"
    )
    q.add_argument(
        "--intervals", type=_floats, default=None, metavar="M,M,...",
        help="stop intervals of the interval study (default 3,5,10,20,30,50)",
    )  # fmt: skip
    q.add_argument(
        "--mark-errors", type=_floats, default=None, metavar="S,S,...",
        help="mark timing errors of the timing study, s (default ±0.002..0.5 and 0)",
    )  # fmt: skip
    q.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=main)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])


def main(args: argparse.Namespace) -> int:
    from daq.study import run_paper
    from daq.study.configs import INTERVALS, MARK_ERRORS

    argv = ["insd", "experiment", "paper", "--out", "DIR", "--seeds", str(args.seeds)]
    out = run_paper(
        args.out,
        seeds=args.seeds,
        jobs=args.jobs,
        intervals=args.intervals or INTERVALS,
        mark_errors=args.mark_errors if args.mark_errors is not None else MARK_ERRORS,
        figures=not args.no_figures,
        progress=not args.quiet,
        command=" ".join(argv),
    )
    print(
        f"{len(out['results'])} runs in {out['wall']:.0f} s; wrote "
        f"{os.path.join(args.out, 'summary.md')}, results.csv and {len(out['figures'])} figures",
        file=sys.stderr,
    )
    return 0
