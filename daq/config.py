"""The daemon's configuration: one TOML file, validated by pydantic models.

Sections (every one optional, every unknown key rejected)::

    [source]       hal.config.SourceConfig      (default: the fake board on a pty)
    calibration = "/etc/insd/calibration.toml"  (or an inline [calibration] table)
    [button]       hal.config.ButtonConfig
    [navigation]   NavigationConfig             (ins.config.NavConfig; angles in degrees)
    [stream]       StreamConfig                 (ZeroMQ PUB)
    [control]      ControlConfig                (ZeroMQ REP, localhost)
    [recording]    RecordingConfig
    [daemon]       DaemonSection                (ring buffer, batching, status)

:func:`load_config` raises :class:`ConfigError` whose message names every bad field
with its reason, e.g. ``stream.pos_rate_hz: Input should be less than or equal to 500``.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from daq.geodesy import Origin
from hal.config import ButtonConfig, CalibrationConfig, FakeSourceConfig, SourceConfig
from ins.config import NavConfig, Strategy


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class ConfigError(ValueError):
    """A configuration that cannot be used; the message names the fields."""


# the fake board's start point when none is configured: a placeholder on the map (the
# study's Chiba latitude; a longitude and height near Tokyo) so that every output has
# geodetic coordinates; any [navigation.origin] replaces it
FAKE_ORIGIN = {"latitude": 35.7, "longitude": 139.7, "height": 40.0}


class NavigationConfig(NavConfig):
    """The navigator's configuration (``ins.config.NavConfig``: its fields, defaults and
    checks), plus the table of control points the daemon reads; the start point's grid
    checked against PROJ (``daq.geodesy.Origin``); the IMU description a table
    (``[navigation.imu]``, docs/imu.md) or the name of one (an IMU TOML file, a preset
    such as "mems", or "accel+gyro" presets), read when the config is."""

    origin: Origin = Field(default_factory=Origin, description="the start point on the Earth")

    @field_validator("imu", mode="before")
    @classmethod
    def _imu_by_name(cls, v):
        if isinstance(v, str):
            from hal.sim.sensors import resolve_imu

            return resolve_imu(v)
        return v
    known_points: str | None = Field(
        None, description="TOML file of control points (ins.knownpoints), strategy smoother"
    )

    @field_validator("known_points")
    @classmethod
    def _known_points_need_the_smoother(cls, v, info):
        strategy = info.data.get("strategy")
        if v and strategy != Strategy.SMOOTHER:
            raise ValueError(f"control points are position updates of strategy 'smoother' "
                             f"(strategy is '{strategy}')")  # fmt: skip
        return v

    def nav_config(self) -> NavConfig:
        return NavConfig(**{k: v for k, v in self if k in NavConfig.model_fields})


class StreamConfig(_Model):
    """The ZeroMQ PUB socket(s) positions, segments, events and status go out on."""

    endpoints: list[str] = Field(
        ["tcp://127.0.0.1:5557"], min_length=1, description="PUB bind addresses"
    )
    ipc: bool = Field(True, description="also bind ipc://$RUNTIME_DIRECTORY/stream.sock")
    pos_rate_hz: float = Field(50.0, gt=0, le=500, description="pos messages per second")
    sndhwm: int = Field(1000, ge=1, description="messages queued per subscriber, then dropped")

    @field_validator("endpoints")
    @classmethod
    def _zmq_addr(cls, v: list[str]) -> list[str]:
        for e in v:
            if "://" not in e:
                raise ValueError(f"{e!r} is not a ZeroMQ endpoint (tcp://host:port, ipc://path)")
        return v


class ControlConfig(_Model):
    """The REP socket for marks, status, new survey and re-level (localhost only)."""

    endpoint: str = Field("tcp://127.0.0.1:5558", description="REP bind address")

    @field_validator("endpoint")
    @classmethod
    def _local(cls, v: str) -> str:
        if v.startswith("tcp://"):
            host = v[6:].rsplit(":", 1)[0]
            if host not in ("127.0.0.1", "localhost", "[::1]", "::1"):
                raise ValueError(f"control must listen on localhost, not {host!r}")
        elif not v.startswith("ipc://"):
            raise ValueError(f"{v!r}: use tcp://127.0.0.1:PORT or ipc://PATH")
        return v


class RecordingConfig(_Model):
    """Every survey recorded to its own directory under ``directory``."""

    enabled: bool = True
    directory: str | None = Field(
        None, description="None: $STATE_DIRECTORY/recordings or ~/.local/state/insd/recordings"
    )
    fsync_interval: float = Field(1.0, gt=0, le=1.0, description="flush+fsync period, s")

    def root(self) -> Path:
        if self.directory:
            return Path(self.directory).expanduser()
        state = os.environ.get("STATE_DIRECTORY", "").split(":")[0]
        if state:
            return Path(state) / "recordings"
        base = os.environ.get("XDG_STATE_HOME") or os.path.expanduser("~/.local/state")
        return Path(base) / "insd" / "recordings"


class DaemonSection(_Model):
    """The acquisition and processing loop."""

    ring_seconds: float = Field(30.0, gt=0, description="ring buffer capacity, s of samples")
    read_frames: int = Field(1024, ge=1, description="frames asked of the source per read")
    read_period_ms: float = Field(
        40.0, ge=0, le=50, description="shortest interval between source reads, ms (0: at once)"
    )
    batch_ms: float = Field(
        10.0,
        gt=0,
        le=200,
        description="the navigator runs at least this often, ms; at once "
        "when a frame due for publishing arrives",
    )
    status_interval: float = Field(1.0, gt=0, description="status messages, s")
    laps: int | None = Field(
        None, ge=1, description="fake board: stop after this many laps (None: run until stopped)"
    )
    lap_surveys: bool = Field(True, description="fake board: each lap is a new survey")
    reopen_backoff: tuple[float, float] = Field(
        (0.5, 8.0), description="first and longest wait before reopening a device, s"
    )
    status_line: Literal["auto", "on", "off"] = "auto"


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
    recording: RecordingConfig = RecordingConfig()
    daemon: DaemonSection = DaemonSection()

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
        """The calibration the config names, loaded (the fake board's, if it is fake)."""
        from hal.calibration import Calibration

        cal = self.calibration
        if cal is None and getattr(self.source, "kind", "") == "fake":
            cal = getattr(self.source, "calibration", None)
        if isinstance(cal, CalibrationConfig):
            return cal
        try:
            return Calibration.load(cal).config
        except FileNotFoundError as e:
            raise ConfigError(f"calibration: file not found: {cal}") from e
        except ValidationError as e:
            raise ConfigError(format_errors(e, prefix=f"calibration ({cal})")) from e

    def known_points_table(self) -> dict:
        """The control points ``navigation.known_points`` names, by name
        (``ins.knownpoints.KnownPoint``); {} without a file."""
        path = self.navigation.known_points
        return load_known_points(path, "navigation.known_points") if path else {}


def with_navigation(data: dict, nav: dict) -> dict:
    """A config mapping (``model_dump(mode="json")``) with the navigation fields
    ``nav`` (``daq.cli.options.given_fields`` of the flags) put over its
    ``[navigation]``, field by field (a nested table such as ``origin`` merged)."""
    out = {**data, "navigation": dict(data.get("navigation", {}))}
    for k, v in nav.items():
        if isinstance(v, dict):
            out["navigation"][k] = {**out["navigation"].get(k, {}), **v}
        else:
            out["navigation"][k] = v.model_dump(mode="json") if hasattr(v, "model_dump") else v
    return out


def load_known_points(path, field: str = "known points") -> dict:
    """The control points of a TOML file (``ins.knownpoints``), by name; ConfigError
    naming ``field`` and the file when it cannot be read."""
    from ins.knownpoints import parse_known_points

    try:
        with open(path, "rb") as f:
            return parse_known_points(tomllib.load(f))
    except FileNotFoundError as e:
        raise ConfigError(f"{field}: file not found: {path}") from e
    except IsADirectoryError as e:
        raise ConfigError(f"{field}: {path} is a directory, not a TOML file") from e
    except OSError as e:
        raise ConfigError(f"{field}: {path}: {e.strerror or e}") from e
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ConfigError(f"{field}: {path}: not valid TOML: {e}") from e
    except ValueError as e:
        raise ConfigError(f"{field}: {path}: {e}") from e


def upgrade(data: dict) -> dict:
    """A daemon config as an older insd wrote it (a recording's snapshot), in today's
    form, navigating its data to the same bits:

    - the start point's keys of ``[navigation]`` moved to ``[navigation.origin]`` (insd
      0.1 had latitude, height, declination there, and no placeholder origin);
    - ``navigation.noise`` (the filter's noise, ``ImuNoise``) became ``navigation.imu``,
      the IMU description: its figures carried over, and no range (the old navigator
      screened no range, so none of the recording's samples is now rejected for one);
    - ``epoch_samples`` and ``detector_window`` (samples) became ``epoch`` and
      ``detector_window`` in seconds: the old counts over the source's rate; and such
      a snapshot navigates as then: ``detector_turns``, ``align_min`` and
      ``bias_window_min`` off.
    """
    nav = data.get("navigation")
    if not isinstance(nav, dict):
        return data
    nav = dict(nav)
    if "origin" not in nav:
        nav["origin"] = {k: nav.pop(k) for k in ("latitude", "height", "declination")
                         if k in nav}  # fmt: skip
    if "noise" in nav:
        nav["imu"] = _imu_from_noise(nav.pop("noise"))
    if "epoch_samples" in nav:
        # counts of samples became times: the same counts at the recording's rate
        src = data.get("source")
        rate = float(src.get("rate_hz", 500.0)) if isinstance(src, dict) else 500.0
        nav["epoch"] = nav.pop("epoch_samples") / rate
        if isinstance(nav.get("detector_window"), int):
            nav["detector_window"] = nav["detector_window"] / rate
        # and the navigator of then: no turns seen at rest, no minimum alignment or
        # bias window
        nav.update(detector_turns=False, align_min=0.0, bias_window_min=0.0)
    return {**data, "navigation": nav}


# ImuNoise's defaults (insd up to the IMU description): a snapshot written with
# exclude_unset may leave any of them out
_NOISE_DEFAULTS = {
    "accel_density": 1e-4 * 9.80665 / math.sqrt(math.pi * 50.0), "accel_bandwidth": 50.0,
    "accel_instability": 20e-6 * 9.80665, "accel_tau": 300.0, "accel_bias": 0.02,
    "gyro_density": 0.06 * math.pi / 180.0 / math.sqrt(math.pi * 20.0),
    "gyro_bandwidth": 20.0, "gyro_instability": 3.0 / 3600.0 * math.pi / 180.0,
    "gyro_tau": 100.0, "gyro_bias": 0.053 * math.pi / 180.0,
    "accel_scale": 8e-4 / math.sqrt(3.0), "accel_misalignment": 5e-4 / math.sqrt(3.0),
}  # fmt: skip


def _imu_from_noise(noise) -> dict:
    """``[navigation.imu]`` from an old ``[navigation.noise]`` (ImuNoise's fields)."""
    if not isinstance(noise, dict):
        return noise
    n = {**_NOISE_DEFAULTS, **noise}

    def triad(k):
        return {"noise_density": n[f"{k}_density"], "bandwidth": n[f"{k}_bandwidth"],
                "bias_instability": n[f"{k}_instability"], "bias_tau": n[f"{k}_tau"],
                "turn_on_bias": n[f"{k}_bias"]}  # fmt: skip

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
    for cand in (b, *(math.nextafter(b, d) for d in (math.inf, -math.inf)),
                 math.nextafter(math.nextafter(b, math.inf), math.inf),
                 math.nextafter(math.nextafter(b, -math.inf), -math.inf)):  # fmt: skip
        if cand / r3 == sigma:
            return cand
    return b


def format_errors(e: ValidationError, prefix: str = "") -> str:
    """One line per error: ``section.field: reason``."""
    lines = []
    for err in e.errors():
        loc = ".".join(str(p) for p in err["loc"] if not _is_tag(p))
        if prefix:
            loc = f"{prefix}.{loc}" if loc else prefix
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key (not allowed)"
        lines.append(f"{loc or '(top level)'}: {msg}")
    return "\n".join(lines)


def _is_tag(p) -> bool:
    # discriminated unions add the tag ("fake", "serial", ...) to the location
    from hal.config import BUILTIN_KINDS

    return isinstance(p, str) and (p in BUILTIN_KINDS or p == "plugin" or "[" in p)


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
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except FileNotFoundError as e:
        raise ConfigError(f"{path}: no such file") from e
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML: {e}") from e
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
    kp = cfg.navigation.known_points
    if kp and not os.path.isabs(kp):
        rel = Path(path).parent / kp
        if rel.exists() and not Path(kp).exists():
            nav = cfg.navigation.model_copy(update={"known_points": str(rel)})
            cfg = cfg.model_copy(update={"navigation": nav})
    return cfg
