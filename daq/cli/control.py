"""``insd mark stop|go``, ``insd mark same N``, ``insd survey new``, ``insd relevel``,
``insd known-point NAME``: requests to the daemon."""

from __future__ import annotations

import json
import sys

from daq.client import CONTROL
from ins.knownpoints import DEFAULT_SIGMA


def _common(p) -> None:
    from daq.cli.keys import add_curve_arguments

    p.add_argument(
        "--endpoint",
        "-e",
        default=CONTROL,
        help="the daemon's control socket (default: %(default)s)",
    )
    p.add_argument("--timeout", type=float, default=2.0, help="s to wait for the daemon")
    add_curve_arguments(p)


def register(sub) -> None:
    p = sub.add_parser(
        "mark",
        help="mark a stop or a go now (software button), or `same N`: the trailer "
        "stands where it stood at stop N (a loop closure, smoother)",
    )
    p.add_argument("kind", choices=["stop", "go", "same"])
    p.add_argument("stop", nargs="?", type=int, help="with `same`: the earlier stop's number")
    _common(p)
    p.set_defaults(func=mark)
    p = sub.add_parser("survey", help="control the survey: `insd survey new` starts a new one")
    p.add_argument("action", choices=["new"])
    _common(p)
    p.set_defaults(func=lambda a: request(a, "new-survey"))
    p = sub.add_parser(
        "relevel",
        help="level roll and pitch again from the standstill, "
        "heading kept: while aligning, or at a stop of strategy stop-and-go "
        "(the smoother levels itself at every stop; the reply says why not)",
    )
    _common(p)
    p.set_defaults(func=lambda a: request(a, "relevel"))
    p = sub.add_parser("known-point", help="the trailer stands on a control point (smoother)")
    p.add_argument("name", help="a point of navigation.known_points, or any name with --at")
    p.add_argument("--at", metavar="N,W,UP", help="its coordinates, m (fixed frame)")
    p.add_argument(
        "--sigma", type=float, help=f"its 1-sigma, m (default: the table's, else {DEFAULT_SIGMA:g})"
    )
    _common(p)
    p.set_defaults(func=known_point)


def request(args, cmd: str, **kw) -> int:
    from daq.cli.keys import curve_kwargs
    from daq.client import Control, DaemonUnreachable

    try:
        reply = Control(args.endpoint, args.timeout, **curve_kwargs(args)).request(cmd, **kw)
    except DaemonUnreachable as e:
        print(f"insd: {e} (is the daemon running?)", file=sys.stderr)
        return 3
    print(json.dumps(reply))
    if not reply.get("ok"):
        return 1
    return 0 if reply.get("accepted", True) else 1


def mark(args) -> int:
    if args.kind == "same":
        if args.stop is None or args.stop < 1:
            print("insd mark same N: give the earlier stop's number (1, 2, ...)", file=sys.stderr)
            return 2
        return request(args, "same-as", stop=args.stop)
    if args.stop is not None:
        print(f"insd mark {args.kind}: takes no stop number", file=sys.stderr)
        return 2
    return request(args, "mark", kind=args.kind)


def known_point(args) -> int:
    kw = {"name": args.name}
    if args.at:
        try:
            kw["r"] = [float(v) for v in args.at.split(",")]
        except ValueError:
            kw["r"] = []
        if len(kw["r"]) != 3:
            print("insd known-point: --at takes three numbers N,W,UP (m)", file=sys.stderr)
            return 2
    if args.sigma is not None:
        kw["sigma"] = args.sigma
    return request(args, "known-point", **kw)
