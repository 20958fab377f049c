"""The IMU description (docs/imu.md): what the navigator knows about its sensors, and
every figure it derives from it.

One ``SensorSpec`` per triad (``accel`` in m/s^2, ``gyro`` in rad/s; the keys of
docs/imu.md, SI throughout, each per-axis value a number or a list of three for the
body axes x, y, z), in an ``ImuSpec``. The filter's process and measurement noise,
its priors, the stationarity detector's per-sample scale and the screen of absurd
samples are derived here, once each; the simulator draws from the same description
(``hal.sim.sensors.SensorModel.from_spec``), and the presets are described in these
terms (``ins.imupresets``, the paper's instrument ``PAPER_IMU`` among them). ``ins``
reads no files: an IMU TOML file is read by ``hal.imufile``.

Units: accelerometer terms in m/s^2 (densities m/s^2/sqrt(Hz), random walks
m/s^2/sqrt(s)), gyro terms in rad/s (rad/s/sqrt(Hz), rad/s/sqrt(s)), times in s,
bandwidths and rates in Hz, scale factors as fractions, misalignments in rad.
"""

from __future__ import annotations

import math
from typing import Annotated

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, model_validator

from .state import N_ACC, N_BA, N_BG, N_DYN, N_GYRO, N_ITAU_A, N_ITAU_G, NOISE_SIZE

DEG = math.pi / 180.0
#: s: the span over which a constant calibration residual (scale factor, misalignment)
#: is taken as white noise by the filter (``ImuSpec.vector``'s dynamic term): about
#: one manoeuvre, a ramp of the trailer or a swing of a foot
DYNAMIC_TAU = 1.0

# a sample beyond its sensor's range by more than this fraction is not a reading (a
# saturated output reads at its range; the margin covers the calibration's scale)
RANGE_MARGIN = 0.05
# without a range in the description, values beyond these are absurd whatever the
# sensor (1000 g, 57,000 deg/s)
ABSURD = {"accel": 1e4, "gyro": 1e3}
# the filter and the detector need some noise even for a perfect sensor
DENSITY_FLOOR = {"accel": 1e-6, "gyro": 1e-8}
PRIOR_FLOOR = 1e-12  # smallest prior 1-sigma (bias, bias wander) given to the filter


def _v3(v) -> tuple[float, float, float]:
    """A number (all three axes) or a list of three, as three floats."""
    a = np.asarray(v, dtype=float)
    if a.ndim > 1 or (a.ndim == 1 and a.shape[0] != 3):
        raise ValueError(f"expected a number or a list of 3 (x, y, z), got {v!r}")
    a = np.broadcast_to(a, (3,))
    if not np.all(np.isfinite(a)):
        raise ValueError(f"must be finite, got {v!r}")
    if np.any(a < 0):
        raise ValueError(f"must be >= 0, got {v!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


def _v3_positive(v) -> tuple[float, float, float]:
    out = _v3(v)
    if min(out) <= 0:
        raise ValueError(f"must be > 0, got {v!r}")
    return out


# per-axis values (x, y, z): a number is taken for all three axes
Axes = Annotated[tuple[float, float, float], BeforeValidator(_v3)]
PositiveAxes = Annotated[tuple[float, float, float], BeforeValidator(_v3_positive)]


class SensorSpec(BaseModel):
    """One triad (docs/imu.md), in the SI unit q of its quantity (m/s^2 or rad/s).

    ``noise_density`` q/sqrt(Hz): white noise (velocity / angle random walk).
    ``bias_instability`` q and ``bias_tau`` s: a first-order Gauss-Markov bias wander,
    its steady 1-sigma and correlation time. ``rate_random_walk`` q/sqrt(s): the bias's
    random walk. ``turn_on_bias`` q: 1-sigma of the bias at switch-on.
    ``scale_factor`` (fraction) and ``misalignment`` (rad): bounds of the residuals
    after calibration. ``range`` q: full scale, +-. ``resolution`` q: one count.
    ``bandwidth`` Hz: -3 dB frequency of the output's first-order low-pass.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    noise_density: Axes = Field(description="q/sqrt(Hz), white noise")
    bias_instability: Axes = Field((0.0,) * 3, description="q, Gauss-Markov bias 1-sigma")
    bias_tau: PositiveAxes | None = Field(None, description="s, its correlation time")
    rate_random_walk: Axes = Field((0.0,) * 3, description="q/sqrt(s), bias random walk")
    turn_on_bias: Axes = Field((0.0,) * 3, description="q, 1-sigma of the bias at switch-on")
    scale_factor: Axes = Field((0.0,) * 3, description="residual scale-factor bound")
    misalignment: Axes = Field((0.0,) * 3, description="rad, residual misalignment bound")
    range: PositiveAxes | None = Field(None, description="q, full scale +-")
    resolution: PositiveAxes | None = Field(None, description="q, one count")
    bandwidth: float | None = Field(
        None, gt=0, allow_inf_nan=False, description="Hz, output low-pass (first order)"
    )

    @model_validator(mode="after")
    def _tau(self) -> SensorSpec:
        if any(self.bias_instability) and self.bias_tau is None:
            raise ValueError("bias_tau: required with a bias_instability (its correlation time, s)")
        return self

    # ------------------------------------------------------------ derivations
    def tau(self) -> np.ndarray:
        """The correlation time per axis, s (100 s where there is no wander to time)."""
        return np.asarray(self.bias_tau if self.bias_tau is not None else (100.0,) * 3)

    def sample_sigma(self, rate_hz: float, floor: float = 0.0) -> float:
        """Per-sample 1-sigma in-band white noise of the largest axis (q) at ``rate_hz``:
        the output filter's N sqrt(pi f_c), or without one the white noise sampled at
        the rate, N sqrt(rate) (what the stationarity detector expects at rest); N at
        least ``floor``."""
        n = max(max(self.noise_density), floor)
        return n * math.sqrt(math.pi * self.bandwidth if self.bandwidth else rate_hz)

    def limit(self, kind: str) -> np.ndarray:
        """Per axis, the largest absolute value a sample may have (q): the range with
        ``RANGE_MARGIN``, or ``ABSURD[kind]`` without a range."""
        if self.range is None:
            return np.full(3, ABSURD[kind])
        return np.asarray(self.range) * (1.0 + RANGE_MARGIN)


class ImuSpec(BaseModel):
    """An IMU: its name, the rate it was measured at (informative: the navigator
    takes the data's rate from the data) and its two triads."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("custom", description="free text")
    rate_hz: float | None = Field(
        None, gt=0, allow_inf_nan=False, description="the sample rate it was measured at, Hz"
    )
    accel: SensorSpec
    gyro: SensorSpec

    # ------------------------------------------------------------ the filter's figures
    def densities(self) -> tuple[np.ndarray, np.ndarray]:
        """White-noise densities per axis (accel m/s^2/sqrt(Hz), gyro rad/s/sqrt(Hz)),
        floored so that even a perfect sensor keeps the filter's statistics finite."""
        return (
            np.maximum(np.asarray(self.accel.noise_density), DENSITY_FLOOR["accel"]),
            np.maximum(np.asarray(self.gyro.noise_density), DENSITY_FLOOR["gyro"]),
        )

    def sample_sigma(self, rate_hz: float) -> tuple[float, float]:
        """Per-sample 1-sigma at rest (accelerometer m/s^2, gyro rad/s), the largest
        axis, with the densities' floor: the stationarity detector's scale."""
        return (
            self.accel.sample_sigma(rate_hz, DENSITY_FLOOR["accel"]),
            self.gyro.sample_sigma(rate_hz, DENSITY_FLOOR["gyro"]),
        )

    def vector(self) -> np.ndarray:
        """The flat float64 vector the filter kernel reads (``ins.eskf.transition``;
        slots named in ``ins.state``): accel density^2 (N_ACC), gyro density^2
        (N_GYRO), the accel bias's random-walk spectral density (N_BA), the gyro's
        (N_BG), 1/tau accel, 1/tau gyro (largest axis; N_ITAU_A, N_ITAU_G), and the
        accelerometers' dynamic error (N_DYN, per body axis, s: per (m/s^2)^2 of
        kinematic acceleration along it, the spectral density of the velocity noise it
        makes).

        The Gauss-Markov wander enters as a random walk of the spectral density
        2 q^2 / tau that drives it (the turn-on bias is a constant, so the filter's
        bias error must not decay), plus the rate random walk K^2."""
        out = np.empty(NOISE_SIZE)
        out[N_ACC], out[N_GYRO] = (np.square(d) for d in self.densities())
        for s, slot in ((self.accel, N_BA), (self.gyro, N_BG)):
            q = np.maximum(np.asarray(s.bias_instability), PRIOR_FLOOR)
            out[slot] = 2.0 * np.square(q) / s.tau() + np.square(s.rate_random_walk)
        out[N_ITAU_A] = 1.0 / float(self.accel.tau().min())
        out[N_ITAU_G] = 1.0 / float(self.gyro.tau().min())
        out[N_DYN] = self.dynamic_var() * DYNAMIC_TAU
        return out

    def dynamic_var(self) -> np.ndarray:
        """Variance of the accelerometers' error per unit of kinematic acceleration
        along each body axis (3,): that axis' column of residuals, its scale factor and
        the other two axes' misalignment, each bound read as uniform (bound^2 / 3). What
        is
        constant in them the filter cannot tell from noise in a manoeuvre as short as a
        foot's swing (4 g for 0.4 s): it enters as velocity noise in proportion to the
        acceleration (``ins.eskf.dynamic_qv``), so a survey of high dynamics keeps an
        honest covariance; on a wheeled platform the body-x column is the filter's DK
        states' and only the other two enter (the trailer's turns)."""
        sf2 = np.square(np.asarray(self.accel.scale_factor, float))
        m2 = np.square(np.asarray(self.accel.misalignment, float))
        return (sf2 + m2.sum() - m2) / 3.0

    def turn_on_sigma(self) -> tuple[np.ndarray, np.ndarray]:
        """The bias priors at switch-on, 1-sigma per axis (accel m/s^2, gyro rad/s)."""
        return (
            np.maximum(np.asarray(self.accel.turn_on_bias), PRIOR_FLOOR),
            np.maximum(np.asarray(self.gyro.turn_on_bias), PRIOR_FLOOR),
        )

    def wander_sigma(self) -> tuple[np.ndarray, np.ndarray]:
        """The bias instability, 1-sigma per axis, floored (accel m/s^2, gyro rad/s)."""
        return (
            np.maximum(np.asarray(self.accel.bias_instability), PRIOR_FLOOR),
            np.maximum(np.asarray(self.gyro.bias_instability), PRIOR_FLOOR),
        )

    def gyro_bias_var(self, seconds: float, estimated: bool = True) -> np.ndarray:
        """Variance per axis of the gyro bias known after ``seconds`` of standstill
        ((rad/s)^2): with the bias ``estimated`` there, the white noise averaged over
        the standstill plus the wander; otherwise the turn-on bias."""
        if not estimated:
            return np.square(self.turn_on_sigma()[1])
        _, g = self.densities()
        return np.square(g) / seconds + np.square(self.wander_sigma()[1])

    def residual_sigma(self) -> tuple[float, float]:
        """1-sigma of the accelerometers' residual scale factor and misalignment, the
        largest axis' bounds read as uniform (bound / sqrt(3)): the prior of the
        filter's body-x sensitivity states (``ins.state.DK``)."""
        return (
            max(self.accel.scale_factor) / math.sqrt(3.0),
            max(self.accel.misalignment) / math.sqrt(3.0),
        )

    def limits(self) -> np.ndarray:
        """The screen's bounds (6,): |f| per accelerometer axis (m/s^2), |w| per gyro
        axis (rad/s); a sample beyond one is rejected like a NaN."""
        return np.concatenate([self.accel.limit("accel"), self.gyro.limit("gyro")])
