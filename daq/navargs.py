"""Command-line options shared by every command that runs the navigator."""

from __future__ import annotations

import argparse

from ins.navigator import GRAVITY_SOURCES, STRATEGIES, NavConfig


def add_nav_arguments(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("navigation")
    g.add_argument("--strategy", choices=STRATEGIES, default="smoother")
    g.add_argument(
        "--bias-correction", action=argparse.BooleanOptionalAction, default=True,
        help="estimate sensor biases at rest and remove them in the next segment",
    )  # fmt: skip
    g.add_argument(
        "--bias-window",
        type=float,
        default=1.0,
        metavar="S",
        help="seconds of the stay, just before each go, used for the biases",
    )
    g.add_argument(
        "--gravity",
        choices=GRAVITY_SOURCES,
        default="measured",
        help="|g| from the alignment standstill, or the normal-gravity formula",
    )
    g.add_argument("--latitude", type=float, default=35.7, metavar="DEG")
    g.add_argument("--height", type=float, default=0.0, metavar="M", help="ellipsoidal height")
    g.add_argument(
        "--heading",
        type=float,
        default=0.0,
        metavar="DEG",
        help="initial heading, clockwise from magnetic north",
    )
    g.add_argument(
        "--declination",
        type=float,
        default=0.0,
        metavar="DEG",
        help="magnetic declination, east positive",
    )
    g.add_argument(
        "--align-seconds",
        type=float,
        default=None,
        metavar="S",
        help="start navigating this long after the first sample without a go mark",
    )


def nav_config(args: argparse.Namespace) -> NavConfig:
    return NavConfig(
        strategy=args.strategy,
        bias_correction=args.bias_correction,
        bias_window=args.bias_window,
        gravity=args.gravity,
        heading=args.heading,
        latitude=args.latitude,
        height=args.height,
        declination=args.declination,
        align_seconds=args.align_seconds,
    )
