"""Pydantic models of the hal sections of the daemon's TOML configuration.

The daemon embeds :data:`SourceConfig`, :class:`CalibrationConfig` and
:class:`ButtonConfig`. Every model forbids unknown keys so a typo in a field
crew's config fails at start-up, naming the field, rather than being ignored.

Example (``[source]`` of the daemon config)::

    [source]
    kind = "serial"
    port = "/dev/serial/by-id/usb-insd_ADC6_A1B2C3-if00-port0"
    baud = 460800
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, Tag, field_validator

from hal.frames import DEFAULT_RATE_HZ
from hal.registry import SourceError, source_class
from hal.scenario import Scenario
from hal.tomlfile import read_toml
from ins.earth import G0

AXES = ("+x", "-x", "+y", "-y", "+z", "-z")


class _Model(BaseModel):
    # inf and nan are valid TOML floats and nowhere a valid setting
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ---------------------------------------------------------------- sources


MIN_RATE_HZ, MAX_RATE_HZ = 1.0, 10000.0  # boards from a slow logger to a fast IMU


class _SourceCommon(_Model):
    rate_hz: float = Field(
        DEFAULT_RATE_HZ,
        ge=MIN_RATE_HZ,
        le=MAX_RATE_HZ,
        description="board sample rate, Hz (1 .. 10000)",
    )
    nch: int = Field(6, ge=1, le=16, description="ADC channels per frame")


class SerialSourceConfig(_SourceCommon):
    """A serial ADC board speaking binary protocol v1 (docs/protocol.md)."""

    kind: Literal["serial"] = "serial"
    port: str = Field(description="device; prefer /dev/serial/by-id/... (stable on replug)")
    baud: int = Field(
        460800, ge=230400, le=12_000_000, description="8N1 line rate; >= 230400 for 500 Hz x 6 ch"
    )
    exclusive: bool = Field(True, description="open with an exclusive lock (TIOCEXCL / flock)")
    read_size: int = Field(4096, ge=1, le=1 << 20, description="bytes asked for per read")
    reconnect_s: float = Field(
        1.0, ge=0.01, le=600, description="retry period after the device vanished, s (0.01 .. 600)"
    )

    @field_validator("port")
    @classmethod
    def _port(cls, v: str) -> str:
        if not v.strip():
            raise ValueError("empty: give the serial device, e.g. /dev/serial/by-id/...")
        return v


class AsciiSerialSourceConfig(SerialSourceConfig):
    """A serial board sending ``$IMU`` text lines; needs 460800 baud at 500 Hz."""

    kind: Literal["serial-ascii"] = "serial-ascii"  # type: ignore[assignment]


class CanSourceConfig(_SourceCommon):
    """A CAN ADC board; frames laid out by a DBC file (default the shipped hal/data/insd.dbc)."""

    kind: Literal["can"] = "can"
    interface: str = Field("socketcan", description="python-can: socketcan, slcan, virtual")
    channel: str = Field("can0", description="e.g. can0, /dev/serial/by-id/... for slcan")
    bitrate: int | None = Field(500000, description="bit/s; None leaves the adapter's setting")
    tty_baudrate: int = Field(115200, description="slcan only: serial rate to the adapter")
    dbc: str | None = Field(None, description="DBC path; None = the shipped hal/data/insd.dbc")
    nch: int = Field(6, ge=6, le=6)
    stale_frames: int = Field(
        16, ge=1, le=2048, description="samples a frame waits for its partner"
    )


class FaultConfig(_Model):
    """Faults the fake board injects (for tests); probabilities are per frame."""

    garbage_prob: float = Field(0.0, ge=0, le=1, description="insert 1..32 random bytes")
    bitflip_prob: float = Field(0.0, ge=0, le=1, description="flip one bit of the frame")
    drop_prob: float = Field(0.0, ge=0, le=1, description="frame never sent")
    counter_jump_at: int | None = Field(None, description="sample index where the counter jumps")
    counter_jump: int = Field(1000, description="size of that jump, samples")
    vanish_at: float | None = Field(None, ge=0, description="simulated time the device vanishes, s")
    vanish_for: float = Field(
        1.0, ge=0, le=3600, description="how long it stays away, s (wall clock)"
    )
    vanish_keeps_sampling: bool = Field(
        False,
        description="the board samples on while the link is away (a pulled USB "
        "cable): the frames of that time never arrive; else it resumes where it left off",
    )
    seed: int = 0


class FakeSourceConfig(_SourceCommon, Scenario):
    """The fake board: the simulated trailer (its ``hal.scenario.Scenario``: route,
    speed, stops, sensors, seed, rate) as real wire bytes on a pty / CAN bus."""

    kind: Literal["fake"] = "fake"
    transport: Literal["serial", "serial-ascii", "can", "slcan"] = "serial"
    pace: Literal["realtime", "fast"] = "realtime"
    button: Literal["din", "gpio", "off"] = Field(
        "din",
        description="how the board presses stop and go at the route's stops: on its "
        "digital input, as GPIO edges, or off (marks come only from insd mark, the page, a "
        "real button)",
    )
    calibration: str | None = Field(
        None, description="TOML; None = the nominal calibration (hal/data/calibration.toml)"
    )
    faults: FaultConfig = FaultConfig()


class ReplaySourceConfig(_SourceCommon):
    """Replay of a recorded frame file (``.npz`` of a FrameBlock) or wire-byte log."""

    kind: Literal["replay"] = "replay"
    path: str
    format: Literal["auto", "frames", "binary", "ascii"] = "auto"
    pace: Literal["realtime", "fast"] = "fast"


class PluginSourceConfig(BaseModel):
    """A backend from the ``insd.sources`` entry point group (or registered with
    ``hal.registry.register_source``); its own options, besides the rate and channels
    every source has."""

    model_config = ConfigDict(extra="allow", frozen=True, allow_inf_nan=False)
    kind: str
    rate_hz: float = Field(
        DEFAULT_RATE_HZ,
        ge=MIN_RATE_HZ,
        le=MAX_RATE_HZ,
        description="board sample rate, Hz (1 .. 10000)",
    )
    nch: int = Field(6, ge=1, le=16, description="ADC channels per frame")

    @field_validator("kind")
    @classmethod
    def _known(cls, v: str) -> str:
        try:
            source_class(v)
        except SourceError as e:
            raise ValueError(str(e)) from None
        except Exception as e:  # noqa: BLE001 - a plugin that fails to import
            raise ValueError(f"source kind {v!r}: its plugin does not load: {e}") from None
        return v


BUILTIN_KINDS = {
    "serial": SerialSourceConfig,
    "serial-ascii": AsciiSerialSourceConfig,
    "can": CanSourceConfig,
    "fake": FakeSourceConfig,
    "replay": ReplaySourceConfig,
}


def _source_tag(v: Any) -> str:
    kind = v.get("kind") if isinstance(v, dict) else getattr(v, "kind", None)
    return kind if kind in BUILTIN_KINDS else "plugin"


SourceConfig = Annotated[
    Annotated[SerialSourceConfig, Tag("serial")]
    | Annotated[AsciiSerialSourceConfig, Tag("serial-ascii")]
    | Annotated[CanSourceConfig, Tag("can")]
    | Annotated[FakeSourceConfig, Tag("fake")]
    | Annotated[ReplaySourceConfig, Tag("replay")]
    | Annotated[PluginSourceConfig, Tag("plugin")],
    Discriminator(_source_tag),
]
"""The ``[source]`` section: one of the builtin kinds, or a plugin's."""


class _SourceSection(_Model):
    source: SourceConfig


def parse_source_config(data: dict) -> BaseModel:
    """Validate a ``[source]`` table (raises pydantic.ValidationError naming the field)."""
    return _SourceSection(source=data).source


# ------------------------------------------------------------ calibration


class AdcConfig(_Model):
    """counts -> volts: ``volts = counts * vref / 2**(bits-1)`` (bipolar, +-vref full scale)."""

    bits: int = Field(24, ge=8, le=32, description="count scale of the frames (24 for all sources)")
    vref: float = Field(10.0, gt=0, description="full scale, V: +-2**(bits-1) counts = +-vref")


Vec3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class TriadConfig(_Model):
    """Three sensors on orthogonal axes: volts -> SI in the body frame.

    For sensor i: ``u_i = (volts[channels[i]] - offset[i]) / sensitivity[i]`` in the
    sensor's unit (G or deg/s), converted to SI (m/s^2 or rad/s), placed on body axis
    ``axis[i]`` with its sign, and the body vector multiplied by ``misalignment``.
    """

    channels: Annotated[list[int], Field(min_length=3, max_length=3)]
    sensitivity: Vec3 = Field(description="V/G (accel) or V/(deg/s) (gyro)")
    offset: Vec3 = Field([0.0, 0.0, 0.0], description="output at zero input, V")
    axis: Annotated[list[str], Field(min_length=3, max_length=3)] = ["+x", "+y", "+z"]
    misalignment: Annotated[list[Vec3], Field(min_length=3, max_length=3)] = [
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, 0.0, 1.0],
    ]

    @field_validator("axis")
    @classmethod
    def _axes(cls, v: list[str]) -> list[str]:
        for a in v:
            if a not in AXES:
                raise ValueError(f"axis {a!r} is not one of {', '.join(AXES)}")
        if len({a[1] for a in v}) != 3:
            raise ValueError(f"axes {v} must name x, y and z once each")
        return v

    @field_validator("sensitivity")
    @classmethod
    def _sens(cls, v: list[float]) -> list[float]:
        if any(s == 0 for s in v):
            raise ValueError("sensitivity must be non-zero")
        return v


class CalibrationConfig(_Model):
    """A calibration file (the nominal one: ``hal/data/calibration.toml``)."""

    adc: AdcConfig = AdcConfig()
    g: float = Field(G0, gt=0, description="m/s^2 per G of the accelerometer sensitivity")
    accel: TriadConfig
    gyro: TriadConfig

    @field_validator("gyro")
    @classmethod
    def _distinct(cls, v: TriadConfig, info) -> TriadConfig:
        acc = info.data.get("accel")
        if acc is not None and set(acc.channels) & set(v.channels):
            raise ValueError("accel and gyro channels overlap")
        return v

    @classmethod
    def load(cls, path: str | Path) -> CalibrationConfig:
        """From a TOML file (``hal.tomlfile.TomlFileError`` when it cannot be read)."""
        return cls.model_validate(read_toml(path))


# ----------------------------------------------------------------- button


class GpioConfig(_Model):
    """A button on a Linux GPIO line (libgpiod v2)."""

    chip: str = Field("/dev/gpiochip0", description="GPIO chip device")
    line: int | str = Field(17, description="line offset or name of the (stop / toggle) button")
    line_go: int | str | None = Field(None, description="two-button mode: the 'go' button")
    active_low: bool = Field(True, description="button pulls the line to ground when pressed")
    bias: Literal["as-is", "pull-up", "pull-down", "disabled"] = "pull-up"


class ButtonConfig(_Model):
    """The stop/go button: where it is wired and how it is operated.

    Modes: ``toggle`` a push button, each press alternates stop and go; ``level`` a
    switch, closed = stopped; ``two-button`` one button for stop, one for go.
    """

    source: Literal["din", "gpio", "none"] = "din"
    mode: Literal["toggle", "level", "two-button"] = "toggle"
    din_bit: int = Field(0, ge=0, le=15, description="board input of the (stop / toggle) button")
    din_bit_go: int = Field(1, ge=0, le=15, description="two-button mode: the 'go' button input")
    din_active_low: bool = Field(False, description="board input reads 0 when pressed")
    debounce_ms: float = Field(20.0, ge=0, le=1000, description="GPIO: edges this soon are bounce")
    initial: Literal["stopped", "moving"] = Field("stopped", description="state at start (toggle)")
    gpio: GpioConfig = GpioConfig()
