"""``insd run [--config FILE]``: the daemon (see daq.daemon)."""

from __future__ import annotations

import logging
import sys


def register(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run the daemon (default: the fake board on a pty, the paper route, lap after lap)",
        description="Acquire, navigate, stream over ZeroMQ and record. With no --config: "
        "the fake board on a pseudo-terminal surveys the built-in route stop-and-go in "
        "real time, lap after lap, each lap a new survey.",
    )
    p.add_argument("--config", "-c", metavar="FILE", help="TOML config (default: embedded)")
    p.add_argument("--check", action="store_true", help="validate the config and exit")
    p.add_argument("--print-config", action="store_true", help="print the effective config")
    p.add_argument("--recordings", metavar="DIR", help="override [recording] directory")
    p.add_argument("--laps", type=int, help="fake board: stop after this many laps")
    p.add_argument("--fast", action="store_true", help="fake board: faster than real time")
    p.add_argument("--no-status-line", action="store_true", help="plain logs even on a tty")
    p.add_argument("-v", "--verbose", action="store_true")
    from daq.cli.options import add_nav_arguments

    add_nav_arguments(p)  # override the config's [navigation], field by field
    p.set_defaults(func=run)


def run(args) -> int:
    from daq.config import ConfigError, check_files, load_config

    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.INFO,
        format="%(levelname)s %(message)s"
        if _under_systemd()
        else "%(asctime)s %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    try:
        cfg = load_config(args.config)
        cfg = _overrides(cfg, args)
        check_files(cfg)
    except ConfigError as e:
        where = args.config or "the embedded default config"
        print(f"insd: invalid configuration ({where}):", file=sys.stderr)
        for line in str(e).splitlines():
            print(f"  {line}", file=sys.stderr)
        return 2
    if args.print_config:
        import json

        print(json.dumps(cfg.model_dump(mode="json"), indent=2))
    if args.check or args.print_config:
        return 0
    from daq.daemon import Daemon

    return Daemon(cfg, status_line=False if args.no_status_line else None).run()


def _overrides(cfg, args):
    from daq.cli.options import given_fields
    from daq.config import ConfigError, parse_config, with_navigation
    from ins.config import NavConfig

    nav = given_fields(NavConfig, args)
    if not (args.recordings or args.laps or args.fast or nav):
        return cfg
    data = with_navigation(cfg.model_dump(mode="json", exclude_unset=False), nav)
    if args.recordings:
        data["recording"]["directory"] = args.recordings
    if args.laps or args.fast:
        if cfg.source.kind != "fake":
            raise ConfigError("--laps/--fast: only for the fake board (source.kind = 'fake')")
        if args.laps:
            data["daemon"]["laps"] = args.laps
        if args.fast:
            # hal's fast pace is as fast as the pty takes it (~100k frames/s): give the
            # ring a whole lap so the navigator's pauses (a stop's correction, an fsync)
            # do not overflow it
            data["source"]["pace"] = "fast"
            data["daemon"]["ring_seconds"] = max(300.0, data["daemon"]["ring_seconds"])
    return parse_config(data)


def _under_systemd() -> bool:
    import os

    return "INVOCATION_ID" in os.environ or "NOTIFY_SOCKET" in os.environ
