"""The simulated trailer: route, motion, truth and sensors of a survey.

``simulate()`` is the one entry point; the parts are importable for studies:
``route`` (geometry), ``profile`` (s(t) with stops), ``truth`` (analytic motion
and ideal sensor signals), ``sensors`` (error models and presets).

Frames and units as in ``ins``: fixed frame Σ(XYZ) X magnetic north, Y west, Z up,
origin at the start; body x forward, y left, z up; SI inside.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ins.earth import Earth

from .profile import Profile
from .route import Route, RouteError, load_route
from .scenario import Scenario
from .sensors import (
    ACCEL_PRESETS,
    GYRO_PRESETS,
    TERMS,
    SensorModel,
    Vibration,
    accel_model,
    gyro_model,
)
from .truth import Truth, compute_truth

__all__ = [
    "ACCEL_PRESETS",
    "GYRO_PRESETS",
    "TERMS",
    "Profile",
    "Route",
    "RouteError",
    "Scenario",
    "SensorModel",
    "SimRun",
    "Truth",
    "Vibration",
    "accel_model",
    "compute_truth",
    "gyro_model",
    "load_route",
    "simulate",
    "simulate_scenario",
]

# Random streams of one seed: each sensor and the road keep their own draws.
ACCEL_STREAM, GYRO_STREAM, VIBRATION_STREAM = 0, 1, 2


@dataclass(frozen=True)
class SimRun:
    """One simulated survey.

    ``samples`` (n,7) float64: t (s), ax ay az (specific force, body, m/s²),
    gx gy gz (angular rate, body, rad/s), as the sensors output them.
    ``marks``: [(kind, t)], kind "go" or "stop", the true moments (s, not snapped
    to samples) motion starts and ends. ``q0`` true initial attitude quaternion
    [w,x,y,z] of C_b^f and ``euler0`` (roll, pitch, yaw) rad. ``saturated``:
    samples clipped per axis, {"accel": (3,), "gyro": (3,)}. ``vibration`` (n,6):
    the road's specific force and angular rate that entered the sensors.
    """

    truth: Truth
    samples: np.ndarray
    marks: list[tuple[str, float]]
    earth: Earth
    route: Route
    profile: Profile
    accel: SensorModel
    gyro: SensorModel
    seed: int | None
    rate: float
    saturated: dict
    vibration: np.ndarray

    @property
    def q0(self) -> np.ndarray:
        return self.truth.q[0]

    @property
    def euler0(self) -> np.ndarray:
        return self.truth.euler[0]

    @property
    def t(self) -> np.ndarray:
        return self.samples[:, 0]


_D = {name: f.default for name, f in Scenario.model_fields.items()}  # the one set of defaults


def simulate(
    route=_D["route"],
    speed: float = _D["speed"],
    interval: float | None = _D["interval"],
    stay: float = _D["stay"],
    gyro=_D["gyro"],
    accel=_D["accel"],
    seed: int | None = _D["seed"],
    rate: float = _D["rate_hz"],
    earth: Earth | None = None,
    align: float = _D["align"],
    final_stay: float = _D["final_stay"],
    vibration: bool | Vibration = _D["vibration"],
    a_peak: float = _D["a_peak"],
    uniform: bool = False,
    residuals: str = _D["residuals"],
) -> SimRun:
    """Simulate one survey of ``route`` (name, TOML path or Route); the keywords and
    their defaults are ``Scenario``'s (``simulate_scenario`` takes one), with richer
    values allowed (a Route, SensorModels, a Vibration).

    ``speed`` cruise speed m/s; ``interval`` m between stops (None: nonstop);
    ``stay`` s at each stop; ``align`` s standstill before the first go;
    ``final_stay`` s at the end; ``a_peak`` peak acceleration of the ramps m/s²;
    ``gyro``/``accel`` a preset name (``GYRO_PRESETS``/``ACCEL_PRESETS``), an IMU
    TOML file (docs/imu.md; an instrument drawn from its description) or a
    SensorModel; ``vibration`` True (default road), False, or a Vibration;
    ``earth`` defaults to ``Earth()`` (latitude 35.7°, the study's Chiba);
    ``rate`` Hz sample rate; ``seed`` keys every random draw; ``residuals``
    "fixed" (the models' scale-factor and misalignment values as given: one
    instrument, surveyed again and again) or "drawn" (drawn per seed within their
    bounds, ``SensorModel.drawn``: a Monte Carlo over instruments of the kind).
    """
    if residuals not in ("fixed", "drawn"):
        raise ValueError(f"residuals: 'fixed' or 'drawn', not {residuals!r}")
    rt = load_route(route)
    earth = Earth() if earth is None else earth
    prof = Profile(
        rt.length, speed=speed, interval=interval, stay=stay, align=align,
        final_stay=final_stay, a_peak=a_peak, uniform=uniform,
    )  # fmt: skip
    n = int(np.floor(prof.duration * rate + 1e-9)) + 1
    t = np.arange(n) / rate
    truth = compute_truth(rt, prof, earth, t)
    if vibration is True:
        vibration = Vibration()
    if vibration:
        vib_f, vib_w = vibration.generate(truth.speed, rate, seed, VIBRATION_STREAM)
    else:
        vib_f = vib_w = None
    # an IMU file is a class of instruments: the one simulated is drawn from it, the
    # same one for every seed unless the residuals are drawn per seed
    who = seed if residuals == "drawn" else 0
    am, gm = accel_model(accel, who), gyro_model(gyro, who)
    if residuals == "drawn":
        am, gm = am.drawn(seed, ACCEL_STREAM), gm.drawn(seed, GYRO_STREAM)
    f, sat_a = am.apply(truth.f_b, rate, seed, ACCEL_STREAM, vib_f)
    w, sat_g = gm.apply(truth.w_ib_b, rate, seed, GYRO_STREAM, vib_w)
    vib = np.zeros((n, 6)) if vib_f is None else np.column_stack([vib_f, vib_w])
    return SimRun(
        truth=truth,
        samples=np.column_stack([t, f, w]),
        marks=prof.marks,
        earth=earth,
        route=rt,
        profile=prof,
        accel=am,
        gyro=gm,
        seed=seed,
        rate=rate,
        saturated={"accel": sat_a, "gyro": sat_g},
        vibration=vib,
    )


def simulate_scenario(scenario: Scenario, earth: Earth | None = None, **overrides) -> SimRun:
    """``simulate`` of a ``Scenario`` (``overrides`` take its richer values)."""
    kw = dict(scenario)
    kw["rate"] = kw.pop("rate_hz")
    return simulate(earth=earth, **{**kw, **overrides})
