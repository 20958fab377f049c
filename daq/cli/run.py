"""``insd run [--config FILE]``: the daemon (see daq.daemon.service)."""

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
    p.add_argument(
        "--fake-button",
        choices=("din", "gpio", "off"),
        help="fake board: how it presses stop and go itself (off: only `insd "
        "mark` and the page do, and the trailer keeps its own timetable, "
        "source.align, interval and stay: by default it leaves at 10 s and stops "
        "every 10 m for 5 s; a first go pressed late is reported as a problem; "
        "default: din, the board's input)",
    )
    p.add_argument("--no-status-line", action="store_true", help="plain logs even on a tty")
    p.add_argument("-v", "--verbose", action="store_true", help="log at debug level")
    from daq.cli.options import add_nav_arguments

    add_nav_arguments(p, triads=True)  # override the config's [navigation], field by field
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
    if args.check and not args.print_config:
        print(f"insd: configuration OK ({args.config or 'the embedded default config'})")
        for line in checked(cfg):
            print(f"  {line}")
    if args.check or args.print_config:
        return 0
    from daq.daemon.service import Daemon

    return Daemon(cfg, status_line=False if args.no_status_line else None).run()


def checked(cfg) -> list[str]:
    """What ``--check`` looked at, one line a part, as the daemon will use it."""
    src, nav = cfg.source, cfg.navigation
    where = {
        "fake": lambda: (
            f"the simulated trailer over {src.transport}, {src.pace}, button {src.button}"
        ),
        "serial": lambda: f"{src.port}",
        "serial-ascii": lambda: f"{src.port}",
        "can": lambda: f"{src.interface} {src.channel}",
    }.get(src.kind, lambda: "")()
    cal = (
        cfg.calibration
        if isinstance(cfg.calibration, str)
        else getattr(src, "calibration", None) or "the nominal calibration"
    )
    origin = nav.origin
    place = (
        f"lat {origin.latitude:g}, lon {origin.longitude:g}, h {origin.height:g} m"
        if origin.geodetic
        else f"latitude {origin.latitude:g} (no longitude: local only)"
    )
    imu = getattr(nav, "imu", None) or getattr(nav, "noise", None)
    lines = [
        f"source: {src.kind} {where}, {src.rate_hz:g} Hz, calibration {cal}",
        f"button: {cfg.button.source} ({cfg.button.mode})",
        f"navigation: {nav.strategy.value}, bias correction "
        f"{'on' if nav.bias_correction else 'off'}, instrument "
        f"{getattr(imu, 'name', None) or 'the study sensors'}; start point {place}",
        f"stream: {', '.join(cfg.stream.endpoints)}",
        f"control: {cfg.control.endpoint}",
        f"nmea: {cfg.nmea.endpoint}" if cfg.nmea_active else "nmea: off",
        _gnss_line(cfg.gnss),
        f"recording: {cfg.recording.root()}" if cfg.recording.enabled else "recording: off",
    ]
    return lines


def _gnss_line(g) -> str:
    if g.source == "none":
        return "gnss: off"
    where = (
        f"gpsd at {g.gpsd}"
        + (f", device {g.device}" if g.device else ", any device but insd's own")
        if g.source == "gpsd"
        else f"NMEA on {g.port} at {g.baud} baud"
    )
    x, y, z = g.lever_arm
    return (
        f"gnss: {where}; lever arm {x:g} {y:g} {z:g} m, sigma floor {g.sigma_floor:g} m, "
        f"latency budget {g.latency_budget:g} s"
    )


def _overrides(cfg, args):
    from daq.cli.options import nav_fields
    from daq.config import ConfigError, parse_config, with_navigation

    nav = nav_fields(args)
    if not (args.recordings or args.laps or args.fast or args.fake_button or nav):
        return cfg
    data = with_navigation(cfg.model_dump(mode="json", exclude_unset=False), nav)
    if args.recordings:
        data["recording"]["directory"] = args.recordings
    if args.laps or args.fast or args.fake_button:
        if cfg.source.kind != "fake":
            raise ConfigError(
                "--laps/--fast/--fake-button: only for the fake board (source.kind = 'fake')"
            )
        if args.fake_button:
            data["source"]["button"] = args.fake_button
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
