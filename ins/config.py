"""The navigation configuration: every knob of the navigator, its default and its
check, defined once.

``insd``'s ``[navigation]`` TOML section and the navigation flags of ``insd simulate``,
``replay`` and ``run`` are derived from this model (``daq.cli.options``): a default
changed here changes everywhere. Angles in degrees, as configured; SI otherwise.
"""

from __future__ import annotations

import math
import re
from enum import StrEnum

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from .earth import DEFAULT_LATITUDE, Earth
from .imu import ImuSpec
from .imupresets import PAPER_IMU


class Strategy(StrEnum):
    """How the navigator uses the stops (``ins.strategies``)."""

    STOP_AND_GO = "stop-and-go"  # the paper's ZUPT and bias correction
    NONSTOP = "nonstop"  # free inertial from the first go on
    SMOOTHER = "smoother"  # error-state filter through every stay, smoothed at each stop


class Gravity(StrEnum):
    """Where the magnitude of gravity comes from."""

    MEASURED = "measured"  # the alignment standstill's specific force
    NORMAL = "normal"  # the normal-gravity formula at the start point


_EPSG = re.compile(r"^EPSG:(\d+)$", re.IGNORECASE)


class Origin(BaseModel):
    """The start point of the survey (the origin of the fixed frame Σ(XYZ)) on the Earth,
    and how Σ turns into the world.

    ``latitude``, ``longitude``: WGS84 geodetic, degrees (north, east positive; the
    longitude unknown: no geodetic outputs); ``height``: ellipsoidal height above WGS84,
    m (not above sea level); ``declination``: magnetic declination at the site, degrees,
    east positive (magnetic north is this far east of true north); ``grid``: a projected
    grid for easting/northing, an EPSG code (``"EPSG:6677"``, a Japanese plane rectangular
    zone; ``"EPSG:32654"``, UTM zone 54N; checked against PROJ where the outputs are
    made, ``daq.outputs.geodesy``); ``point``: instead of latitude and longitude, the name of a
    known point whose geodetic coordinates are the start point's.

    The latitude and height also set the Earth model (Earth rate, normal gravity).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    latitude: float = Field(
        DEFAULT_LATITUDE,
        ge=-90.0,
        le=90.0,
        allow_inf_nan=False,
        description="start point latitude, deg WGS84 (Earth rate and normal gravity too)",
    )
    longitude: float | None = Field(
        None,
        ge=-180.0,
        le=180.0,
        allow_inf_nan=False,
        description="start point longitude, deg WGS84 east (none: no geodetic outputs)",
    )
    height: float = Field(
        0.0,
        ge=-1000.0,
        le=10000.0,
        allow_inf_nan=False,
        description="start point ellipsoidal height, m",
    )
    declination: float = Field(
        0.0,
        ge=-180.0,
        le=180.0,
        allow_inf_nan=False,
        description="magnetic declination, deg east (magnetic north this far east of true north)",
    )
    grid: str | None = Field(
        None, description='projected grid for easting/northing, an EPSG code ("EPSG:6677")'
    )
    point: str | None = Field(
        None, description="the start point is this known point (its latitude, longitude and height)"
    )

    @field_validator("grid")
    @classmethod
    def _epsg(cls, v):
        if v is None:
            return v
        m = _EPSG.match(v.strip())
        if not m:
            raise ValueError(f'{v!r} is not an EPSG code (write it as "EPSG:6677")')
        return f"EPSG:{int(m.group(1))}"

    @model_validator(mode="after")
    def _placed(self) -> Origin:
        given = self.model_fields_set
        if self.point is not None and {"latitude", "longitude"} & given:
            raise ValueError(
                "give the start point's latitude and longitude or a known "
                "point's name (point), not both"
            )
        if self.grid is not None and self.point is None and not {"latitude", "longitude"} <= given:
            missing = ", ".join(k for k in ("latitude", "longitude") if k not in given)
            raise ValueError(
                f"grid {self.grid!r} needs the origin's latitude and longitude (missing: {missing})"
            )
        return self

    @property
    def geodetic(self) -> bool:
        """Whether the start point is on the map (a longitude: geodetic outputs)."""
        return self.longitude is not None


DETECTOR_MAX = 1024  # the detector's largest window, samples (ins.detector.DET_MAX)
# the samples' rate, Hz, where neither their source nor the samples tell it (a survey of one
# sample): a board's default rate (hal.frames.DEFAULT_RATE_HZ, the same figure)
DEFAULT_RATE_HZ = 500.0
#: the known point's default gate: chi-square with 3 degrees at 99.9 %
KNOWN_POINT_GATE = 16.27


class NavConfig(BaseModel):
    """What the navigator needs to know (frozen; unknown keys are errors)."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_enum_values=False)

    strategy: Strategy = Field(
        Strategy.SMOOTHER,
        description="smoother (filter and smoother through every stay), "
        "stop-and-go (the paper's method) or nonstop (free inertial)",
    )
    bias_correction: bool = Field(
        True,
        description="estimate sensor biases at rest (the alignment standstill, then "
        "before each go) and remove them in the next segment",
    )
    bias_window: float = Field(
        1.0, gt=0, description="s of each stay, just before the go, averaged for the biases"
    )
    bias_window_min: float = Field(
        0.5,
        ge=0,
        description="shortest still time a stay's biases are estimated from, s; "
        "a shorter stay keeps the previous biases (stop-and-go; 0: any)",
    )
    align_min: float = Field(
        1.0,
        ge=0,
        description="shortest alignment standstill, s: a shorter one (or one "
        "that moves) fails the alignment, its positions invalid (0: any)",
    )
    gravity: Gravity = Field(
        Gravity.MEASURED,
        description="|g| from the alignment standstill (absorbs the vertical "
        "accelerometer's bias and scale error), or the normal-gravity formula",
    )
    heading: float = Field(
        0.0, ge=-360.0, le=360.0, description="initial heading, deg clockwise from magnetic north"
    )
    origin: Origin = Field(default_factory=Origin, description="the start point on the Earth")
    align_seconds: float | None = Field(
        None,
        gt=0,
        description="start navigating this long after the first sample, s, "
        "even without a go mark (data with no button)",
    )
    max_gap: float = Field(
        0.02,
        gt=0,
        description="a time step longer than this while moving invalidates the "
        "positions until the next stop, s",
    )
    max_rest_buffer: float = Field(
        60.0, gt=0, description="s of standstill kept for the alignment and late marks"
    )
    imu: ImuSpec = Field(
        PAPER_IMU,
        description="the IMU description (docs/imu.md; default: the paper's "
        "JA-5V and FOG): the filter's noise and priors, the detector's scale and the "
        "sensors' range follow from it",
    )
    epoch: float = Field(
        0.02,
        gt=0,
        le=1.0,
        description="filter epoch, s (smoother): the covariance is "
        "propagated and the updates taken once per epoch, of at least one sample",
    )
    zupt_sigma: float = Field(
        0.005, gt=0, description="1-sigma of a zero-velocity update, m/s (smoother)"
    )
    settle: float = Field(
        1.0,
        ge=0,
        description="s of updates at rest into a stay before its segment is "
        "smoothed and published (smoother)",
    )
    zupt_lever: float = Field(
        0.1,
        ge=0,
        le=2.0,
        description="m from the sensor to the axis a platform standing "
        "still may turn about (a foot rolling heel to toe, a cart turned by hand): a stay "
        "the detector sees move takes its zero-velocity updates with this lever times "
        "the rate measured as their noise (smoother)",
    )
    detector_window: float = Field(
        0.05,
        gt=0,
        le=0.5,
        description="stationarity detector window, s (at least 2 samples, at most 1024)",
    )
    detector_turns: bool = Field(
        True,
        description="the detector sees turns (the mean rate against the bias "
        "estimate): a platform turned at a stop is not still, and the paper's method "
        "follows the turn (off: the window's variance only, as insd 0.1)",
    )
    detector_threshold: float | None = Field(
        None,
        gt=0,
        description="stationarity detector threshold, in units of the sensors' "
        "noise variance (the statistic is about 6 at rest); none: its quantile at rest "
        "from the IMU description, scaled by the rest measured at the alignment "
        "(ins.stationarity.threshold)",
    )
    heading_sigma: float = Field(
        0.05, gt=0, description="1-sigma of the initial heading, deg (smoother)"
    )
    nhc: bool = Field(
        True,
        description="the non-holonomic constraint of a wheeled platform while moving: "
        "no sideways or vertical body velocity (smoother; off for a platform that slides "
        "or is carried)",
    )
    nhc_sigma: float = Field(
        0.05, gt=0, description="1-sigma of the non-holonomic constraint, m/s (smoother)"
    )
    refine_marks: bool = Field(
        True,
        description="move button marks to where the data says motion ended or began "
        "(smoother, whole-survey processing)",
    )
    max_history: float = Field(
        60.0,
        ge=0,
        description="s of filter history a known point's closure spreads back "
        "over (smoother; about 0.12 MB of memory a second)",
    )
    known_point_gate: float = Field(
        KNOWN_POINT_GATE,
        ge=0,
        description="a known point's test: the squared distance "
        "from the estimate in units of its and the estimate's covariance (chi-square, 3 "
        "degrees; 16.27 is 99.9 %) beyond which the point is refused as a blunder, a wrong "
        "name or a typo (smoother; 0: no test)",
    )
    gnss_correlation: float = Field(
        20.0,
        ge=0,
        description="s over which a GNSS fix's error is correlated (multipath, "
        "the satellites' geometry): a fix taken dt after the previous weighs as one of "
        "variance sigma^2 (1 + this / dt), so a minute of fixes counts as the few "
        "independent ones it holds and the covariance stays honest (smoother)",
    )
    segment_max_s: float = Field(
        60.0,
        gt=0,
        description="s: with GNSS fixes and no stop, a segment ends at the "
        "first fix this long after the last one smoothed (smoother; the memory it holds)",
    )

    @model_validator(mode="before")
    @classmethod
    def _moved(cls, data):
        if isinstance(data, dict):
            moved = [k for k in ("latitude", "height", "declination") if k in data]
            if moved:
                raise ValueError(
                    f"{', '.join(moved)}: moved to [navigation.origin] (the start "
                    "point: latitude, longitude, height, declination, grid)"
                )
            if "noise" in data:
                raise ValueError(
                    "noise: replaced by imu, the IMU description of docs/imu.md "
                    "([navigation.imu], or --imu FILE.toml)"
                )
        return data

    @model_validator(mode="after")
    def _finite(self) -> NavConfig:
        for name, value in self:
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{name}: must be a finite number, not {value}")
        return self

    @model_validator(mode="after")
    def _windows(self) -> NavConfig:
        if self.bias_window_min > self.bias_window:
            raise ValueError(
                f"bias_window_min: {self.bias_window_min:g} s is longer than "
                f"bias_window ({self.bias_window:g} s)"
            )
        return self

    def samples(self, name: str, rate_hz: float) -> int:
        """The number of samples of the time field ``name`` (``epoch``,
        ``detector_window``) at ``rate_hz``: the nearest count, at least the field's
        minimum (1 sample an epoch, 2 a detector window); ValueError naming the field
        when it does not fit the rate."""
        least, most = {"epoch": (1, None), "detector_window": (2, DETECTOR_MAX)}[name]
        n = max(least, int(round(getattr(self, name) * rate_hz)))
        if most is not None and n > most:
            raise ValueError(
                f"{name}: {getattr(self, name):g} s is {n} samples at "
                f"{rate_hz:g} Hz, more than {most}"
            )
        return n

    def earth(self) -> Earth:
        o = self.origin
        return Earth(math.radians(o.latitude), o.height, math.radians(o.declination))

    def replace(self, **changes) -> NavConfig:
        """A copy with ``changes``, validated like the original; the fields given stay
        the ones given (with ``changes``), so that what was chosen is still told apart
        from the defaults."""
        given = {k: getattr(self, k) for k in self.model_fields_set}
        return type(self).model_validate({**given, **changes})
