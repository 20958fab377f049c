"""The ``insd`` command line: parsing and printing only, over the library's modules.

Each module of ``COMMANDS`` defines ``register(subparsers)``, which adds its
sub-command(s) and sets ``func`` on the parser to a callable ``(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMANDS = ("run", "subscribe", "control", "status", "simulate", "replay", "export", "report",
            "calibrate", "experiment", "bench", "keys")  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="insd", description="Real-time strap-down inertial survey (stop-and-go ZUPT)."
    )
    from daq import __version__

    parser.add_argument("--version", action="version", version=f"insd {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"daq.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from daq.cli.options import OptionError

    try:
        return int(args.func(args) or 0)
    except OptionError as e:
        print(f"insd {args.command}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
