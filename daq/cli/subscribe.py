"""``insd subscribe [--topic pos] [--endpoint ...]``: print stream messages as JSON lines."""

from __future__ import annotations

import json
import sys

from daq.client import STREAM


def register(sub) -> None:
    p = sub.add_parser("subscribe", help="print the daemon's stream as JSON lines")
    p.add_argument(
        "--topic",
        "-t",
        action="append",
        choices=["pos", "seg", "event", "status"],
        help="topic to print (repeatable; default: all)",
    )
    p.add_argument(
        "--endpoint", "-e", default=STREAM, help="the daemon's stream (default: %(default)s)"
    )
    p.add_argument("--count", "-n", type=int, help="exit after this many messages (default: never)")
    p.add_argument(
        "--timeout",
        type=float,
        help="exit after this many seconds of silence, 1 if nothing came (default: wait for ever)",
    )
    p.add_argument("--validate", action="store_true", help="check each against its schema")
    from daq.cli.keys import add_curve_arguments

    add_curve_arguments(p)
    p.set_defaults(func=run)


def run(args) -> int:
    from daq.cli.keys import curve_kwargs
    from daq.client import subscribe

    def silent(seconds: float) -> None:
        if n == 0:  # nothing ever came: say why it may be (once; then keep waiting)
            print(
                f"insd subscribe: nothing from {args.endpoint} in {seconds:g} s: is the "
                "daemon running (insd status)? waiting ...",
                file=sys.stderr,
            )

    n = 0
    try:
        for topic, data in subscribe(
            args.endpoint,
            args.topic,
            args.timeout,
            validate=args.validate,
            raw=True,
            on_silence=silent,
            **curve_kwargs(args),
        ):
            sys.stdout.write(f'{{"topic": {json.dumps(topic)}, "payload": {data.decode()}}}\n')
            sys.stdout.flush()
            n += 1
            if args.count and n >= args.count:
                break
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        return 0
    if args.timeout and not n:
        print(
            f"insd subscribe: no message from {args.endpoint} in {args.timeout:g} s",
            file=sys.stderr,
        )
        return 1
    return 0
