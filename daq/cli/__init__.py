"""The ``insd`` command line: parsing and printing only, over the library's modules.

Each module of ``COMMANDS`` defines ``register(subparsers)``, which adds its
sub-command(s) and sets ``func`` on the parser to a callable ``(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

COMMANDS = (
    "run",
    "subscribe",
    "control",
    "status",
    "simulate",
    "replay",
    "adjust",
    "export",
    "report",
    "calibrate",
    "experiment",
    "bench",
    "keys",
)


class _Version(argparse.Action):
    """``--version``: the installed metadata is read only when asked (35 ms of imports)."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, **kw):
        super().__init__(option_strings, dest, nargs=0, help="show the version and exit", **kw)

    def __call__(self, parser, namespace, values, option_string=None):
        from daq import __version__

        print(f"insd {__version__}")  # on stdout, as argparse's own version action
        parser.exit()


class _HelpWithDefaults(argparse.HelpFormatter):
    """Every option's help ends with its default, unless it names it already or has
    none worth saying (None, False: a flag)."""

    def _get_help_string(self, action) -> str:
        h = action.help or ""
        d = action.default
        if (
            not action.option_strings
            or "default" in h
            or h == argparse.SUPPRESS
            or d is None
            or d is False
            or d is argparse.SUPPRESS
        ):
            return h
        shown = (
            ",".join(f"{x:g}" if isinstance(x, float) else str(x) for x in d)
            if (isinstance(d, tuple | list))
            else f"{d:g}"
            if isinstance(d, float)
            else str(d)
        )
        return f"{h} (default: {shown})" if h else f"default: {shown}"


class _Parser(argparse.ArgumentParser):
    """The parser of insd and, through ``add_subparsers``, of every command."""

    def __init__(self, *args, formatter_class=_HelpWithDefaults, **kw):
        super().__init__(*args, formatter_class=formatter_class, **kw)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser; when ``argv`` starts with a command that has a module of its own
    name (``replay``, ``run``, ...), only that module is imported and registered, so a
    command does not pay for the others' imports (``insd replay`` starts 0.1 s
    sooner). Otherwise (help, ``mark`` of the ``control`` module, a typo) all are."""
    parser = _Parser(
        prog="insd", description="Real-time strap-down inertial survey (stop-and-go ZUPT)."
    )
    parser.add_argument("--version", action=_Version)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    first = argv[0] if argv else None
    for name in (first,) if first in COMMANDS else COMMANDS:
        importlib.import_module(f"daq.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from daq.cli.options import OptionError
    from daq.extras import MissingExtra

    try:
        return int(args.func(args) or 0)
    except OptionError as e:
        print(f"insd {args.command}: error: {e}", file=sys.stderr)
        return 2
    except MissingExtra as e:  # a library of an extra that is not installed: which one
        print(f"insd {args.command}: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # the reader went away (insd status | head -2): what it wanted it has; the rest,
        # and the flush at exit, go nowhere instead of into a traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())
