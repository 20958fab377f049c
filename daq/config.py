"""The daemon's configuration: one TOML file, validated by pydantic models.

Sections (every one optional, every unknown key rejected)::

    [source]       hal.config.SourceConfig      (default: the fake board on a pty)
    calibration = "/etc/insd/calibration.toml"  (or an inline [calibration] table)
    [button]       hal.config.ButtonConfig
    [navigation]   NavigationConfig             (ins.config.NavConfig; angles in degrees)
    [stream]       StreamConfig                 (ZeroMQ PUB)
    [control]      ControlConfig                (ZeroMQ REP, localhost)
    [nmea]         daq.outputs.nmea.NmeaConfig          (NMEA 0183 over TCP / a pty, for gpsd)
    [gnss]         hal.gnss.config.GnssConfig   (fixes from gpsd or an NMEA receiver)
    [recording]    RecordingConfig
    [web]          daq.web.config.WebConfig     (the live page and its JSON API)
    [daemon]       DaemonSection                (ring buffer, batching, status)
    [security]     SecurityConfig               (CURVE beyond loopback, ipc group)

:func:`load_config` raises :class:`ConfigError` whose message names every bad field
with its reason, e.g. ``stream.pos_rate_hz: Input should be less than or equal to 500``.
"""

from __future__ import annotations

import math
import os
import re
import tempfile
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from daq.client import CONTROL, STREAM
from daq.outputs.geodesy import Origin
from daq.outputs.nmea import NmeaConfig, parse_endpoint
from daq.web.config import WebConfig
from hal import tomlfile
from hal.config import ButtonConfig, CalibrationConfig, FakeSourceConfig, SourceConfig
from hal.frames import DEFAULT_RATE_HZ
from hal.gnss.config import GnssConfig
from ins.config import NavConfig
from ins.earth import DEFAULT_LATITUDE


class _Model(BaseModel):
    # inf and nan are valid TOML floats and nowhere a valid setting
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the fields."""


# the fake board's start point when none is configured: a placeholder on the map (the
# study's Chiba latitude; a longitude and height near Tokyo) so that every output has
# geodetic coordinates; any [navigation.origin] replaces it
POS_RATE_HZ = 50.0  # pos messages a second unless [stream] says otherwise
FAKE_ORIGIN = {"latitude": DEFAULT_LATITUDE, "longitude": 139.7, "height": 40.0}


class NavigationConfig(NavConfig):
    """The navigator's configuration (``ins.config.NavConfig``: its fields, defaults and
    checks), plus the table of control points the daemon reads; the start point's grid
    checked against PROJ (``daq.outputs.geodesy.Origin``); the IMU description a table
    (``[navigation.imu]``, docs/imu.md) or the name of one (an IMU TOML file, a preset
    such as "mems", or "accel+gyro" presets), read when the config is."""

    origin: Origin = Field(default_factory=Origin, description="the start point on the Earth")

    @field_validator("imu", mode="before")
    @classmethod
    def _imu_by_name(cls, v):
        if isinstance(v, str):
            from hal.imufile import resolve_imu

            return resolve_imu(v)
        return v

    known_points: str | None = Field(
        None, description="TOML file of control points (ins.knownpoints), strategy smoother"
    )

    @field_validator("known_points")
    @classmethod
    def _known_points_need_a_strategy_that_takes_them(cls, v, info):
        from ins.strategies import STRATEGIES

        strategy = info.data.get("strategy")
        if v and strategy is not None and not STRATEGIES[strategy].takes_known_points:
            takers = " or ".join(f"'{s}'" for s, c in STRATEGIES.items() if c.takes_known_points)
            raise ValueError(
                f"control points are position updates of strategy {takers} "
                f"(strategy is '{strategy}')"
            )
        return v

    def nav_config(self) -> NavConfig:
        return NavConfig(**{k: v for k, v in self if k in NavConfig.model_fields})


def _tcp_port(endpoint: str) -> None:
    """ValueError unless a ``tcp://`` endpoint ends in a port ZeroMQ can bind: 0..65535,
    or ``*`` for any (other transports are ZeroMQ's to check)."""
    if not endpoint.startswith("tcp://"):
        return
    host, colon, port = endpoint[6:].rpartition(":")
    if not (colon and host):
        raise ValueError(f"{endpoint!r}: tcp://HOST:PORT needs its port")
    if port != "*" and not (port.isdigit() and int(port) <= 65535):
        raise ValueError(f"{endpoint!r}: port {port!r} is not 0..65535 (or * for any)")


class StreamConfig(_Model):
    """The ZeroMQ PUB socket(s) positions, segments, events and status go out on."""

    endpoints: list[str] = Field([STREAM], min_length=1, description="PUB bind addresses")
    ipc: bool = Field(True, description="also bind ipc://$RUNTIME_DIRECTORY/stream.sock")
    pos_rate_hz: float = Field(POS_RATE_HZ, gt=0, le=500, description="pos messages per second")
    sndhwm: int = Field(1000, ge=1, description="messages queued per subscriber, then dropped")

    @field_validator("endpoints")
    @classmethod
    def _zmq_addr(cls, v: list[str]) -> list[str]:
        for e in v:
            if "://" not in e:
                raise ValueError(f"{e!r} is not a ZeroMQ endpoint (tcp://host:port, ipc://path)")
            _tcp_port(e)
        return v


class ControlConfig(_Model):
    """The REP socket for marks, status, new survey and re-level (localhost, or beyond it
    with CURVE and a list of clients: ``[security]``)."""

    endpoint: str = Field(
        CONTROL,
        description="REP bind address "
        "(tcp://127.0.0.1:PORT or ipc://PATH; beyond loopback: [security])",
    )

    @field_validator("endpoint")
    @classmethod
    def _transport(cls, v: str) -> str:
        if not v.startswith(("tcp://", "ipc://")):
            raise ValueError(f"{v!r}: use tcp://127.0.0.1:PORT or ipc://PATH")
        _tcp_port(v)
        return v


class RecordingConfig(_Model):
    """Every survey recorded to its own directory under ``directory``."""

    enabled: bool = True
    directory: str | None = Field(
        None, description="None: $STATE_DIRECTORY/recordings or ~/.local/state/insd/recordings"
    )
    fsync_interval: float = Field(1.0, gt=0, le=1.0, description="flush+fsync period, s")
    warn_free_mb: float = Field(
        200.0,
        ge=0,
        description="an event and the page's warning when the recording's disk has less free, MB",
    )
    reserve_free_mb: float = Field(
        20.0,
        ge=0,
        description="recording stops (closed, replayable) when the disk has less "
        "free, MB; navigating and publishing go on",
    )

    def root(self) -> Path:
        if self.directory:
            return Path(self.directory).expanduser()
        state = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
        if state:
            return Path(state) / "recordings"
        base = os.environ.get("XDG_STATE_HOME") or os.path.expanduser("~/.local/state")
        return Path(base) / "insd" / "recordings"


MAX_RING_FRAMES = 1_000_000  # about 42 MB at 6 channels (counter, host time, counts, din)


class DaemonSection(_Model):
    """The acquisition and processing loop."""

    ring_seconds: float = Field(
        30.0,
        gt=0,
        le=3600,
        description="ring buffer capacity, s of samples (at most 1,000,000 frames at the "
        "board's rate)",
    )
    read_frames: int = Field(
        1024, ge=1, le=65536, description="frames asked of the source per read"
    )
    read_period_ms: float = Field(
        50.0, ge=0, le=50, description="shortest interval between source reads, ms (0: at once)"
    )
    batch_ms: float = Field(
        10.0,
        gt=0,
        le=200,
        description="the navigator runs at least this often, ms; at once "
        "when a frame due for publishing arrives",
    )
    status_interval: float = Field(
        1.0, ge=0.05, le=60, description="status messages, s (0.05 .. 60)"
    )
    laps: int | None = Field(
        None, ge=1, description="fake board: stop after this many laps (None: run until stopped)"
    )
    lap_surveys: bool = Field(True, description="fake board: each lap is a new survey")
    reopen_backoff: tuple[float, float] = Field(
        (0.5, 8.0),
        description="first and longest wait before reopening a device, s "
        "(0.01 <= first <= longest <= 600)",
    )
    status_line: Literal["auto", "on", "off"] = "auto"
    scheduling: Literal["inherit", "fifo", "rr"] = Field(
        "inherit",
        description="the daemon's CPU scheduling: inherit (as started: under "
        "systemd the unit's CPUSchedulingPolicy=), or real time, fifo or rr, at `priority`, "
        "set by the daemon for all its threads (needs CAP_SYS_NICE or LimitRTPRIO=, and "
        "RestrictRealtime=no; the page's server stays a normal process)",
    )
    priority: int | None = Field(
        None,
        ge=1,
        le=99,
        description="the real-time priority with scheduling fifo or rr, "
        "1 .. 99 (None: daq.daemon.realtime.DEFAULT_PRIORITY, 10)",
    )

    @model_validator(mode="after")
    def _priority_needs_policy(self) -> DaemonSection:
        if self.priority is not None and self.scheduling == "inherit":
            raise ValueError(
                f"priority: {self.priority} is a real-time priority: "
                "set daemon.scheduling = 'fifo' or 'rr' too"
            )
        return self

    @field_validator("reopen_backoff")
    @classmethod
    def _backoff(cls, v: tuple[float, float]) -> tuple[float, float]:
        first, longest = v
        if not 0.01 <= first <= longest <= 600:
            # a wait of 0 or less is a busy loop at 100 % CPU while the device is away
            raise ValueError(f"[{first:g}, {longest:g}]: need 0.01 <= first <= longest <= 600 (s)")
        return v


class SecurityConfig(_Model):
    """Who may connect (daq.security): CURVE on every socket bound beyond loopback, the
    ipc sockets mode 0660 for a group. Loopback tcp and ipc endpoints stay plain."""

    curve_secret: str | None = Field(
        None,
        description="the daemon's CURVE keypair, a .key_secret file of insd keys (mode "
        "0600); a relative path is in $CREDENTIALS_DIRECTORY (systemd LoadCredential=), else "
        "next to the config; needed for any endpoint beyond loopback",
    )
    curve_clients: str | None = Field(
        None,
        description="directory of the public keys (*.key) of the clients let in; none: "
        "any client that knows the daemon's public key (the stream only: a control socket "
        "beyond loopback needs it)",
    )
    insecure: bool = Field(
        False,
        description="serve beyond loopback without CURVE: anyone who reaches the port "
        "reads the stream and, on control, marks and starts surveys",
    )
    ipc_group: str | None = Field(
        None, description="group of the ipc sockets, mode 0660 (none: the daemon's group)"
    )

    def secret_path(self) -> Path | None:
        """Where the daemon's keypair is (None: no CURVE)."""
        if not self.curve_secret:
            return None
        p = Path(self.curve_secret).expanduser()
        cred = os.environ.get("CREDENTIALS_DIRECTORY", "")
        return Path(cred) / p if cred and not p.is_absolute() else p


class DaemonConfig(_Model):
    """The whole ``insd run`` configuration."""

    source: SourceConfig = FakeSourceConfig()
    calibration: str | CalibrationConfig | None = Field(
        None, description="TOML path or inline table; None: the nominal calibration"
    )
    button: ButtonConfig = ButtonConfig()
    navigation: NavigationConfig = NavigationConfig()
    stream: StreamConfig = StreamConfig()
    control: ControlConfig = ControlConfig()
    nmea: NmeaConfig = NmeaConfig()
    gnss: GnssConfig = GnssConfig()
    recording: RecordingConfig = RecordingConfig()
    web: WebConfig = WebConfig()
    daemon: DaemonSection = DaemonSection()
    security: SecurityConfig = SecurityConfig()

    @model_validator(mode="after")
    def _consistent(self) -> DaemonConfig:
        """What no single field can check: the fields against each other."""
        src, rate = self.source, float(self.source.rate_hz)
        frames = self.daemon.ring_seconds * rate
        if frames > MAX_RING_FRAMES:
            raise ValueError(
                f"daemon.ring_seconds: {self.daemon.ring_seconds:g} s at "
                f"{rate:g} Hz is {frames:.3g} frames; at most "
                f"{MAX_RING_FRAMES:,} (about 42 MB)"
            )
        if self.stream.pos_rate_hz > rate:
            raise ValueError(
                f"stream.pos_rate_hz: {self.stream.pos_rate_hz:g} Hz is more "
                f"than the board's {rate:g} Hz (source.rate_hz)"
            )
        if self.navigation.max_gap < 1.5 / rate:
            # every sample step would be a gap: positions invalid from the first go on
            raise ValueError(
                f"navigation.max_gap: {self.navigation.max_gap:g} s is less "
                f"than 1.5 sample periods at {rate:g} Hz; set it to at least "
                f"{1.5 / rate:.3g} s"
            )
        self._secure()
        self._no_gnss_loop()
        if src.kind != "fake":  # (by value: a recording's snapshot lists every field)
            for name, unset in (("laps", None), ("lap_surveys", True)):
                if getattr(self.daemon, name) != unset:
                    raise ValueError(
                        f"daemon.{name}: only for the fake board (source.kind "
                        f"= 'fake'), not {src.kind!r}"
                    )
        return self

    def _secure(self) -> None:
        """Nothing served beyond loopback unless with CURVE, or insecure on purpose."""
        from daq.security import is_local

        sec = self.security
        wide = [("stream.endpoints", e) for e in self.stream.endpoints if not is_local(e)]
        if not is_local(self.control.endpoint):
            wide.append(("control.endpoint", self.control.endpoint))
        if sec.insecure:
            return
        nmea = self.nmea.endpoint
        if self.nmea_active and not is_local(nmea) and not self.nmea.allow_remote:
            raise ValueError(
                f"nmea.endpoint: {nmea} is not on loopback: NMEA has no "
                "authentication (CURVE cannot cover it), anyone who reaches it "
                "reads the positions; set nmea.allow_remote = true to serve it "
                "so, or security.insecure = true"
            )
        for field, e in wide:
            if not sec.curve_secret:
                where = "localhost" if field == "control.endpoint" else "loopback"
                raise ValueError(
                    f"{field}: {e} is not on {where}: anyone who reaches it "
                    f"could {'mark' if field.startswith('control') else 'read'}"
                    "; give security.curve_secret (a keypair of insd keys) or "
                    "set security.insecure = true"
                )
            if field == "control.endpoint" and not sec.curve_clients:
                raise ValueError(
                    f"control.endpoint: {e} is beyond loopback: list the clients "
                    "it takes marks from in security.curve_clients (a directory "
                    "of their public keys, insd keys --client)"
                )

    def _no_gnss_loop(self) -> None:
        """insd never reads its own NMEA back as fixes: a GNSS source that can only be
        insd's own output is refused, naming both fields (reports of insd's own device
        through gpsd are dropped at run time, ``hal.gnss.config.OwnDevices``)."""
        from hal.gnss.config import device_endpoint, same_path, same_tcp

        g, n = self.gnss, self.nmea
        if g.source == "none" or not self.nmea_active:
            return
        loop = "insd would read its own positions back as fixes"
        own = parse_endpoint(n.endpoint)
        if g.source == "nmea" and same_path(g.port, n.pty):
            raise ValueError(
                f"gnss.port: {g.port} is insd's own NMEA output (nmea.pty = "
                f"{n.pty!r}): {loop}; give the receiver's port"
            )
        if g.source == "gpsd" and same_tcp(g.address, own):
            raise ValueError(
                f"gnss.gpsd: {g.gpsd} is insd's own NMEA server (nmea.endpoint "
                f"= {n.endpoint!r}), not gpsd: {loop}"
            )
        if g.source == "gpsd" and g.device:
            ep = device_endpoint(g.device)
            if ep is not None and same_tcp(ep, own) or ep is None and same_path(g.device, n.pty):
                what = f"nmea.endpoint = {n.endpoint!r}" if ep else f"nmea.pty = {n.pty!r}"
                raise ValueError(
                    f"gnss.device: {g.device} is insd's own NMEA output "
                    f"({what}) as gpsd reads it: {loop}; name the "
                    "receiver's device"
                )

    def web_blocked(self) -> str | None:
        """Why the page's server cannot reach the daemon, or None. It reads the stream
        and sends marks as a local client, without keys: with CURVE beyond loopback it
        needs a plain stream endpoint (ipc or loopback) and the control socket on
        localhost."""
        from daq.security import is_local

        if self.security.insecure:
            return None
        if not is_local(self.control.endpoint):
            why = f"control.endpoint {self.control.endpoint} speaks CURVE"
        elif not (self.stream.ipc or any(is_local(e) for e in self.stream.endpoints)):
            why = "every stream endpoint speaks CURVE"
        else:
            return None
        return (
            f"the page's server reads the stream and sends marks as a local client, "
            f"and {why}: keep stream.ipc = true (or a tcp://127.0.0.1 endpoint) and "
            "control.endpoint on localhost, or set web.enabled = false"
        )

    @model_validator(mode="after")
    def _web_reaches_the_daemon(self):
        """Asked for explicitly, a page that cannot reach the daemon is an error; on by
        default it is left off (the daemon says why at start)."""
        if self.web.enabled and "enabled" in self.web.model_fields_set:
            why = self.web_blocked()
            if why:
                raise ValueError(f"web.enabled: {why}")
        return self

    @model_validator(mode="after")
    def _nmea_needs_the_map(self):
        """NMEA carries latitude and longitude: asked for explicitly without an origin
        on the Earth it is an error; on by default it is left off (``nmea_active``)."""
        if self.nmea.enabled:
            origin = self.navigation.origin
            if not (origin.geodetic or origin.point):
                raise ValueError(
                    "nmea.enabled: NMEA needs the start point on the Earth: set "
                    "[navigation.origin] latitude and longitude"
                )
        return self

    @property
    def nmea_active(self) -> bool:
        """Whether the daemon serves NMEA: enabled and the origin has a longitude."""
        return self.nmea.enabled is not False and self.navigation.origin.geodetic

    def snapshot(self) -> dict:
        """The config as a recording keeps it (JSON types, every field): what the daemon
        did, so that it validates again at replay. NMEA left off for want of an origin on
        the Earth is recorded off (``enabled = true`` in it would read as asked for)."""
        d = self.model_dump(mode="json", exclude={"web": {"token"}})  # the page's token
        d["nmea"]["enabled"] = bool(self.nmea_active)
        return d

    @model_validator(mode="before")
    @classmethod
    def _fake_origin(cls, data):
        """The fake board's placeholder start point, unless one is configured."""
        if not isinstance(data, dict):
            return data
        src = data.get("source", {})
        kind = src.get("kind", "fake") if isinstance(src, dict) else getattr(src, "kind", "")
        nav = data.get("navigation", {})
        if kind != "fake" or not isinstance(nav, dict) or "origin" in nav:
            return data
        return {**data, "navigation": {**nav, "origin": FAKE_ORIGIN}}

    @model_validator(mode="after")
    def _fits_the_rate(self) -> DaemonConfig:
        """The navigation's times in samples at the board's rate (a window too long
        for the detector is refused here, not at the first go)."""
        rate = getattr(self.source, "rate_hz", None)
        if rate:
            for name in ("epoch", "detector_window"):
                try:
                    self.navigation.samples(name, float(rate))
                except ValueError as e:
                    raise ValueError(f"navigation.{e}") from None
        return self

    def calibration_config(self) -> CalibrationConfig:
        """The calibration the config names, loaded (the fake board's, if it is fake) and
        checked against the frames: every channel it reads must be in them
        (``source.nch``). ConfigError naming the field and the file."""
        from hal.calibration import DEFAULT_PATH

        cal = self.calibration
        field = "calibration"
        if cal is None and getattr(self.source, "kind", "") == "fake":
            cal = getattr(self.source, "calibration", None)
            field = "source.calibration"
        if isinstance(cal, CalibrationConfig):
            out = cal
        else:
            path = DEFAULT_PATH if cal is None else cal
            data = read_toml(path, field)
            try:
                out = CalibrationConfig.model_validate(data)
            except ValidationError as e:
                raise ConfigError(format_errors(e, prefix=f"{field} ({path})")) from e
        used = sorted(out.accel.channels + out.gyro.channels)
        nch = self.source.nch
        if used[-1] >= nch or used[0] < 0:
            raise ConfigError(
                f"source.nch: {nch} channels a frame, but the calibration reads "
                f"channels {used} (accel.channels {out.accel.channels}, "
                f"gyro.channels {out.gyro.channels})"
            )
        return out

    def known_points_table(self) -> dict:
        """The control points ``navigation.known_points`` names, by name
        (``ins.knownpoints.KnownPoint``), the geodetic ones placed in the fixed frame by
        the origin; {} without a file."""
        path = self.navigation.known_points
        if not path:
            return {}
        field = "navigation.known_points"
        return localize_points(load_known_points(path, field), self.navigation.origin, field)

    def placed(self) -> DaemonConfig:
        """This config with ``navigation.origin.point`` resolved: the start point's
        latitude, longitude and height from that known point (a recording's snapshot
        then holds the coordinates, not a name)."""
        origin = self.navigation.origin
        if origin.point is None:
            return self
        if not self.navigation.known_points:
            raise ConfigError(
                f"navigation.origin.point: {origin.point!r} names a known "
                "point, but navigation.known_points names no file"
            )
        table = load_known_points(self.navigation.known_points, "navigation.known_points")
        new = place_origin(origin, table, "navigation.origin.point")
        nav = self.navigation.model_copy(update={"origin": new})
        return self.model_copy(update={"navigation": nav})


def place_origin(origin, table: dict, field: str = "origin.point"):
    """``origin`` with its ``point`` replaced by that known point's WGS84 coordinates
    (declination and grid kept; the grid checked again for the new place); ConfigError
    naming ``field`` when the point is missing or given only in the fixed frame."""
    name = origin.point
    if name not in table:
        known = ", ".join(sorted(table)) or "none"
        raise ConfigError(f"{field}: no known point named {name!r} (the file has: {known})")
    p = table[name]
    if p.geodetic is None:
        raise ConfigError(
            f"{field}: known point {name!r} is given in the fixed frame (north, "
            "west, up); the start point needs its latitude, longitude and "
            "height"
        )
    lat, lon, h = p.geodetic
    data = origin.model_dump(include=origin.model_fields_set - {"point"})
    try:
        return type(origin).model_validate(data | {"latitude": lat, "longitude": lon, "height": h})
    except ValidationError as e:
        raise ConfigError(format_errors(e, prefix=field.rsplit(".", 1)[0])) from None


def localize_points(table: dict, origin, field: str = "known points") -> dict:
    """The points with the geodetic ones placed in the fixed frame Σ(XYZ) of ``origin``
    (``daq.outputs.geodesy.geodetic_to_local``); ConfigError naming ``field`` when a point is
    geodetic and the origin is not on the map."""
    from dataclasses import replace

    from daq.outputs.geodesy import geodetic_to_local

    out = {}
    for name, p in table.items():
        if p.geodetic is not None:
            if origin is None or not origin.geodetic:
                raise ConfigError(
                    f"{field}: known point {name!r} is given by latitude and "
                    "longitude: the start point needs them too "
                    "([navigation.origin] latitude, longitude)"
                )
            p = replace(p, r=geodetic_to_local(*p.geodetic, origin)[0])
        out[name] = p
    return out


def read_toml(path, field: str | None = None) -> dict:
    """A TOML file's table; ConfigError naming ``field`` (if given) and the file when it
    cannot be read (``hal.tomlfile``: missing, a directory, unreadable, not UTF-8 or
    not TOML)."""
    try:
        return tomlfile.read_toml(path)
    except tomlfile.TomlFileError as e:
        raise ConfigError(f"{field}: {e}" if field else str(e)) from e


def with_navigation(data: dict, nav: dict) -> dict:
    """A config mapping (``model_dump(mode="json")``) with the navigation fields
    ``nav`` (``daq.cli.options.nav_fields`` of the flags) put over its
    ``[navigation]``, field by field (a nested table such as ``origin`` merged; a
    function of the config's value, such as ``--gyro`` over its ``imu``, applied)."""
    out = {**data, "navigation": dict(data.get("navigation", {}))}
    for k, v in nav.items():
        if callable(v):
            v = v(out["navigation"].get(k, NavConfig.model_fields[k].get_default()))
        if isinstance(v, dict):
            out["navigation"][k] = {**out["navigation"].get(k, {}), **v}
        else:
            out["navigation"][k] = v.model_dump(mode="json") if hasattr(v, "model_dump") else v
    return out


def load_known_points(path, field: str = "known points") -> dict:
    """The control points of a TOML file (``ins.knownpoints``), by name; ConfigError
    naming ``field`` and the file when it cannot be read."""
    from ins.knownpoints import parse_known_points

    data = read_toml(path, field)
    try:
        return parse_known_points(data)
    except ValueError as e:
        raise ConfigError(f"{field}: {path}: {e}") from e


def _on_the_earth(data: dict) -> bool:
    """Whether a daemon config's data places the start point on the Earth."""
    nav = data.get("navigation")
    origin = nav.get("origin") if isinstance(nav, dict) else None
    return isinstance(origin, dict) and (
        origin.get("longitude") is not None or origin.get("point") is not None
    )


def upgrade(data: dict) -> dict:
    """A daemon config as an older insd wrote it (a recording's snapshot), in today's
    form, navigating its data to the same bits:

    - the start point's keys of ``[navigation]`` moved to ``[navigation.origin]`` (insd
      0.1 had latitude, height, declination there, and no placeholder origin);
    - ``navigation.noise`` (the filter's noise, ``ImuNoise``) became ``navigation.imu``,
      the IMU description: its figures carried over, and no range (the old navigator
      screened no range, so none of the recording's samples is now rejected for one);
    - ``nmea.enabled = true`` without an origin on the Earth (insd 0.2.0 recorded NMEA's
      default so before ``DaemonConfig.snapshot``): it was off;
    - an NMEA endpoint beyond loopback without ``nmea.allow_remote``: it was served so;
    - ``epoch_samples`` and ``detector_window`` (samples) became ``epoch`` and
      ``detector_window`` in seconds: the old counts over the source's rate; and such
      a snapshot navigates as then: ``detector_turns``, ``align_min`` and
      ``bias_window_min`` off.
    """
    from daq.security import is_local

    nmea = data.get("nmea")
    if isinstance(nmea, dict) and nmea.get("enabled") is True and not _on_the_earth(data):
        # insd 0.2.0 recorded the default as if asked for; without an origin it was off
        data = {**data, "nmea": {**nmea, "enabled": False}}
    nmea = data.get("nmea")
    if (
        isinstance(nmea, dict)
        and "allow_remote" not in nmea
        and not is_local(str(nmea.get("endpoint", "tcp://127.0.0.1:0")))
    ):
        # before nmea.allow_remote, NMEA was served beyond loopback without asking
        data = {**data, "nmea": {**nmea, "allow_remote": True}}
    nav = data.get("navigation")
    if not isinstance(nav, dict):
        return data
    nav = dict(nav)
    if "origin" not in nav:
        nav["origin"] = {k: nav.pop(k) for k in ("latitude", "height", "declination") if k in nav}
    if "noise" in nav:
        nav["imu"] = _imu_from_noise(nav.pop("noise"))
    if "epoch_samples" in nav:
        # counts of samples became times: the same counts at the recording's rate
        src = data.get("source")
        rate = DEFAULT_RATE_HZ
        if isinstance(src, dict):
            rate = float(src.get("rate_hz", rate))
        nav["epoch"] = nav.pop("epoch_samples") / rate
        if isinstance(nav.get("detector_window"), int):
            nav["detector_window"] = nav["detector_window"] / rate
        # and the navigator of then: no turns seen at rest, no minimum alignment or
        # bias window
        nav.update(detector_turns=False, align_min=0.0, bias_window_min=0.0)
    return {**data, "navigation": nav}


def _noise_defaults() -> dict:
    """ImuNoise's defaults (insd up to the IMU description), which a snapshot written
    with exclude_unset may leave out: the paper's instrument (``ins.imupresets``), its
    residuals' bounds as the 1-sigma ImuNoise held (bound / sqrt(3)); the same bits."""
    from ins.imupresets import PAPER_IMU

    out = {}
    for k, s in (("accel", PAPER_IMU.accel), ("gyro", PAPER_IMU.gyro)):
        out |= {
            f"{k}_density": s.noise_density[0],
            f"{k}_bandwidth": s.bandwidth,
            f"{k}_instability": s.bias_instability[0],
            f"{k}_tau": s.bias_tau[0],
            f"{k}_bias": s.turn_on_bias[0],
        }
    return out | {
        "accel_scale": PAPER_IMU.accel.scale_factor[0] / math.sqrt(3.0),
        "accel_misalignment": PAPER_IMU.accel.misalignment[0] / math.sqrt(3.0),
    }


def _imu_from_noise(noise) -> dict:
    """``[navigation.imu]`` from an old ``[navigation.noise]`` (ImuNoise's fields)."""
    if not isinstance(noise, dict):
        return noise
    n = {**_noise_defaults(), **noise}

    def triad(k):
        return {
            "noise_density": n[f"{k}_density"],
            "bandwidth": n[f"{k}_bandwidth"],
            "bias_instability": n[f"{k}_instability"],
            "bias_tau": n[f"{k}_tau"],
            "turn_on_bias": n[f"{k}_bias"],
        }

    accel = triad("accel")
    # ImuNoise held the residuals' 1-sigma; the description holds their bounds, from
    # which the filter takes bound / sqrt(3): the bound that gives back the same bits
    accel["scale_factor"] = _bound_of_sigma(float(n["accel_scale"]))
    accel["misalignment"] = _bound_of_sigma(float(n["accel_misalignment"]))
    return {"name": "upgraded from navigation.noise", "accel": accel, "gyro": triad("gyro")}


def _bound_of_sigma(sigma: float) -> float:
    """The float b with b / sqrt(3) == sigma exactly (the neighbour of sigma sqrt(3)
    that rounds back; sigma sqrt(3) itself when none does)."""
    r3 = math.sqrt(3.0)
    b = sigma * r3
    for cand in (
        b,
        *(math.nextafter(b, d) for d in (math.inf, -math.inf)),
        math.nextafter(math.nextafter(b, math.inf), math.inf),
        math.nextafter(math.nextafter(b, -math.inf), -math.inf),
    ):
        if cand / r3 == sigma:
            return cand
    return b


def recording_problem(root: Path) -> str | None:
    """Why recordings cannot be written under ``root`` (None if they can), found by
    trying: the directories missing on its path are made, a file is made in it, and
    all of it removed again (permissions alone do not tell: root, read-only mounts)."""
    p, missing = Path(root), []
    while not os.path.lexists(p) and p.parent != p:
        missing.append(p)
        p = p.parent
    if not p.is_dir():
        return f"{p} is not a directory"
    where = root
    try:
        for where in reversed(missing):
            os.mkdir(where)
        where = root
        fd, name = tempfile.mkstemp(prefix=".insd-check-", dir=root)
        os.close(fd)
        os.unlink(name)
    except OSError as e:
        what = "create" if where in missing else "write in"
        return f"cannot {what} {where}: {e.strerror or e}"
    finally:
        for d in missing:  # deepest first; only what this check made
            try:
                os.rmdir(d)
            except OSError:
                pass
    return None


def check_security(cfg: DaemonConfig) -> None:
    """The key files and the group ``[security]`` names, as the daemon will read them."""
    from daq import security

    sec = cfg.security
    checks = (
        ("curve_secret", lambda: sec.curve_secret and security.load_keypair(sec.secret_path())),
        ("curve_clients", lambda: sec.curve_clients and security.client_keys(sec.curve_clients)),
        ("ipc_group", lambda: security.group_id(sec.ipc_group)),
    )
    for field, check in checks:
        try:
            check()
        except security.KeyFileError as e:
            raise ConfigError(f"security.{field}: {e}") from None


def check_files(cfg: DaemonConfig) -> None:
    """What the config names outside itself, as the daemon will use it: the calibration
    (and its channels against the frames), the known points, the recording directory.
    ConfigError naming the field; ``insd run`` calls it with --check and at start."""
    cfg.calibration_config()
    cfg.known_points_table()
    check_security(cfg)
    if cfg.recording.enabled:
        root = cfg.recording.root()
        why = recording_problem(root)
        if why:
            field = "recording.directory" if cfg.recording.directory else "recording"
            raise ConfigError(f"{field}: recordings cannot go to {root}: {why}")


def format_errors(e: ValidationError, prefix: str = "") -> str:
    """One line per error: ``section.field: reason`` (a check across fields names its
    fields itself)."""
    errors = e.errors()
    # an inline table that fails is also "not a string" (calibration = path | table)
    tabled = {err["loc"][0] for err in errors if "CalibrationConfig" in err["loc"]}
    lines = []
    for err in errors:
        if err["loc"][-1:] == ("str",) and err["loc"][0] in tabled:
            continue
        loc = ".".join(str(p) for p in err["loc"] if not _is_tag(p))
        if prefix:
            loc = f"{prefix}.{loc}" if loc else prefix
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            msg = "unknown key (not allowed)"
        named = re.match(r"([a-z_][a-z0-9_.]*): ", msg)
        if named and not loc:  # a check across sections names its field itself
            loc, msg = named.group(1), msg[named.end() :]
        elif named and loc.endswith(named.group(1)):  # said twice
            msg = msg[named.end() :]
        elif named and "." not in loc:  # a section's check names its field
            loc, msg = f"{loc}.{named.group(1)}", msg[named.end() :]
        lines.append(f"{loc}: {msg}" if loc else msg)
    return "\n".join(lines)


def _is_tag(p) -> bool:
    # discriminated unions add the tag ("fake", "serial", ...) to the location, plain
    # unions the member's type
    from hal.config import BUILTIN_KINDS

    return isinstance(p, str) and (
        p in BUILTIN_KINDS or p in ("plugin", "CalibrationConfig") or "[" in p
    )


def parse_config(data: dict) -> DaemonConfig:
    """Validate a config mapping (raises :class:`ConfigError`)."""
    try:
        return DaemonConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(format_errors(e)) from e


def load_config(path: str | Path | None) -> DaemonConfig:
    """Read and validate a TOML config file; ``None`` gives the embedded default."""
    if path is None:
        return DaemonConfig()
    data = read_toml(path)
    nav = data.get("navigation")
    imu = nav.get("imu") if isinstance(nav, dict) else None
    if isinstance(imu, str) and imu.endswith(".toml") and not os.path.isabs(imu):
        rel = Path(path).parent / imu  # an IMU file beside the config
        if rel.exists() and not Path(imu).exists():
            data = {**data, "navigation": {**data["navigation"], "imu": str(rel)}}
    cfg = parse_config(data)
    if isinstance(cfg.calibration, str) and not os.path.isabs(cfg.calibration):
        rel = Path(path).parent / cfg.calibration
        if rel.exists() and not Path(cfg.calibration).exists():
            cfg = cfg.model_copy(update={"calibration": str(rel)})
    sec = cfg.security
    for key in ("curve_secret", "curve_clients"):
        v = getattr(sec, key)
        if v and not os.path.isabs(v) and (Path(path).parent / v).exists() and not Path(v).exists():
            sec = sec.model_copy(update={key: str(Path(path).parent / v)})
    if sec is not cfg.security:
        cfg = cfg.model_copy(update={"security": sec})
    kp = cfg.navigation.known_points
    if kp and not os.path.isabs(kp):
        rel = Path(path).parent / kp
        if rel.exists() and not Path(kp).exists():
            nav = cfg.navigation.model_copy(update={"known_points": str(rel)})
            cfg = cfg.model_copy(update={"navigation": nav})
    return cfg.placed()
