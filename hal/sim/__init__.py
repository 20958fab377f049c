"""The simulated trailer: route, motion, truth and sensors of a survey.

``simulate_chunks()`` makes a survey chunk by chunk in bounded memory (a day's
survey as easily as a few minutes'); ``simulate()`` is the same survey at once,
the chunks put together. The parts are importable for studies: ``route``
(geometry), ``profile`` (s(t) with stops), ``truth`` (analytic motion and ideal
sensor signals), ``sensors`` (error models and presets).

Frames and units as in ``ins``: fixed frame Σ(XYZ) X magnetic north, Y west, Z up,
origin at the start; body x forward, y left, z up; SI inside.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from hal.scenario import Scenario
from ins.earth import Earth

from .gait import FootProfile, Gait
from .profile import Profile
from .route import Route, RouteError, load_route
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
    "SimChunk",
    "SimChunks",
    "SimRun",
    "Truth",
    "Vibration",
    "accel_model",
    "compute_truth",
    "gyro_model",
    "load_route",
    "simulate",
    "simulate_chunks",
    "simulate_scenario",
    "simulate_scenario_chunks",
]

# Random streams of one seed: each sensor and the road keep their own draws.
ACCEL_STREAM, GYRO_STREAM, VIBRATION_STREAM = 0, 1, 2
# Samples per chunk (33 s at 500 Hz): the making of a chunk takes about 2 kB a
# sample at its peak, so this keeps a survey of any length to some 35 MB, and
# longer chunks are no faster.
CHUNK = 16384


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


@dataclass(frozen=True)
class SimChunk:
    """Successive samples of a simulated survey (``SimChunks``), n of them.

    ``start``: the index of the first in the survey; ``samples`` (n,7),
    ``vibration`` (n,6) as ``SimRun``'s; ``truth``: the ``Truth`` of these samples;
    ``saturated``: this chunk's clipped samples per axis, {"accel": (3,), "gyro": (3,)}.
    """

    start: int
    samples: np.ndarray
    truth: Truth
    vibration: np.ndarray
    saturated: dict

    @property
    def t(self) -> np.ndarray:
        return self.samples[:, 0]

    def __len__(self) -> int:
        return len(self.samples)


class SimChunks:
    """A simulated survey made chunk by chunk (``simulate_chunks`` builds one).

    Iterating gives ``SimChunk``s of ``chunk`` samples (the last one shorter), from
    the first sample to the last; each iteration makes the survey afresh, the same
    bits. The truth is analytic in time and every random stream and filter of the
    sensors and the road carries its state from chunk to chunk, so the chunks put
    together are the same survey bit for bit whatever ``chunk`` is (``run``), and
    the memory is a chunk's, whatever the survey's length.

    Known before the first chunk: ``route``, ``profile``, ``earth``, ``marks``
    (the profile's go and stop times, s), the instruments ``accel`` and ``gyro``
    (``SensorModel``, drawn if the survey's are), ``vibration`` (a ``Vibration``
    or None), ``seed``, ``rate`` (Hz), ``n`` (samples) and ``duration`` (s).
    ``saturated`` counts the clipped samples per axis of the chunks made so far by
    the latest iteration.
    """

    def __init__(
        self,
        route: Route,
        profile: Profile,
        earth: Earth,
        accel: SensorModel,
        gyro: SensorModel,
        vibration: Vibration | None,
        seed: int | None,
        rate: float,
        chunk: int = CHUNK,
    ) -> None:
        if isinstance(chunk, bool) or not isinstance(chunk, int | np.integer) or chunk < 1:
            raise ValueError(f"chunk: a number of samples >= 1, not {chunk!r}")
        self.route, self.profile, self.earth = route, profile, earth
        self.accel, self.gyro, self.vibration = accel, gyro, vibration
        self.seed, self.rate, self.chunk = seed, rate, int(chunk)
        self.n = int(np.floor(profile.duration * rate + 1e-9)) + 1
        self.saturated = {"accel": np.zeros(3, np.int64), "gyro": np.zeros(3, np.int64)}

    @property
    def marks(self) -> list[tuple[str, float]]:
        return self.profile.marks

    @property
    def duration(self) -> float:
        """Time of the last sample, s."""
        return (self.n - 1) / self.rate

    def __len__(self) -> int:
        """The number of chunks."""
        return -(-self.n // self.chunk)

    def __iter__(self) -> Iterator[SimChunk]:
        rate, seed = self.rate, self.seed
        road = self.vibration and self.vibration.stream(rate, seed, VIBRATION_STREAM)
        acc = self.accel.stream(rate, seed, ACCEL_STREAM)
        gyr = self.gyro.stream(rate, seed, GYRO_STREAM)
        self.saturated = {"accel": np.zeros(3, np.int64), "gyro": np.zeros(3, np.int64)}
        for i in range(0, self.n, self.chunk):
            t = np.arange(i, min(i + self.chunk, self.n)) / rate
            if isinstance(self.profile, FootProfile):
                truth = self.profile.truth(self.route, self.earth, t)
            else:
                truth = compute_truth(self.route, self.profile, self.earth, t)
            if road is None:
                vib_f = vib_w = None
                vib = np.zeros((len(t), 6))
            else:
                vib_f, vib_w = road(truth.speed)
                vib = np.column_stack([vib_f, vib_w])
            f, sat_a = acc(truth.f_b, vib_f)
            force = None
            if gyr.needs_force:  # the specific force on the gyros: the accelerometers' input
                force = truth.f_b if vib_f is None else truth.f_b + vib_f
            w, sat_g = gyr(truth.w_ib_b, vib_w, force)
            self.saturated = {
                "accel": self.saturated["accel"] + sat_a,
                "gyro": self.saturated["gyro"] + sat_g,
            }
            yield SimChunk(
                start=i,
                samples=np.column_stack([t, f, w]),
                truth=truth,
                vibration=vib,
                saturated={"accel": sat_a, "gyro": sat_g},
            )

    def run(self) -> SimRun:
        """The whole survey: the chunks written into arrays of its length."""
        samples, vib = np.empty((self.n, 7)), np.empty((self.n, 6))
        truth = None
        for c in self:
            j = slice(c.start, c.start + len(c))
            if truth is None:
                truth = {
                    k: np.empty((self.n, *v.shape[1:]), v.dtype) for k, v in vars(c.truth).items()
                }
            for k, v in vars(c.truth).items():
                truth[k][j] = v
            samples[j], vib[j] = c.samples, c.vibration
        return SimRun(
            truth=Truth(**truth),
            samples=samples,
            marks=self.marks,
            earth=self.earth,
            route=self.route,
            profile=self.profile,
            accel=self.accel,
            gyro=self.gyro,
            seed=self.seed,
            rate=self.rate,
            saturated=dict(self.saturated),
            vibration=vib,
        )


_D = {name: f.default for name, f in Scenario.model_fields.items()}  # the one set of defaults


def simulate_chunks(
    route=_D["route"],
    motion: str = _D["motion"],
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
    warm_up: float = _D["warm_up"],
    chunk: int = CHUNK,
) -> SimChunks:
    """A survey of ``route`` (name, TOML path or Route) to be made ``chunk`` samples
    at a time (``SimChunks``: iterate it); the keywords and their defaults are
    ``Scenario``'s (``simulate_scenario`` takes one), with richer values allowed (a
    Route, SensorModels, a Vibration).

    ``motion`` "cart" (the trailer: the keywords below) or "foot" (a walking foot,
    ``hal.sim.gait``: its swings and stances, ``align`` and ``final_stay`` only);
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
    bounds, ``SensorModel.drawn``: a Monte Carlo over instruments of the kind);
    ``warm_up`` K the sensors warm by after switch-on (``SensorModel.warm_up``).
    """
    if residuals not in ("fixed", "drawn"):
        raise ValueError(f"residuals: 'fixed' or 'drawn', not {residuals!r}")
    rt = load_route(route)
    earth = Earth() if earth is None else earth
    if motion == "foot":
        prof = FootProfile(rt.length, Gait(), align=align, final_stay=final_stay)
        vibration = False  # a foot's stance is its own (the gait's rock and sway)
    elif motion == "cart":
        prof = Profile(
            rt.length,
            speed=speed,
            interval=interval,
            stay=stay,
            align=align,
            final_stay=final_stay,
            a_peak=a_peak,
            uniform=uniform,
        )
    else:
        raise ValueError(f"motion: 'cart' or 'foot', not {motion!r}")
    if vibration is True:
        vibration = Vibration()
    # an IMU file is a class of instruments: the one simulated is drawn from it, the
    # same one for every seed unless the residuals are drawn per seed
    who = seed if residuals == "drawn" else 0
    am, gm = accel_model(accel, who), gyro_model(gyro, who)
    if residuals == "drawn":
        am, gm = am.drawn(seed, ACCEL_STREAM), gm.drawn(seed, GYRO_STREAM)
    if warm_up:
        am, gm = replace(am, warm_up=float(warm_up)), replace(gm, warm_up=float(warm_up))
    return SimChunks(rt, prof, earth, am, gm, vibration or None, seed, rate, chunk)


def simulate(
    route=_D["route"],
    motion: str = _D["motion"],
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
    warm_up: float = _D["warm_up"],
) -> SimRun:
    """Simulate one survey of ``route`` at once: ``simulate_chunks`` (the keywords
    are its) put together, the same bits."""
    return simulate_chunks(
        route,
        motion=motion,
        speed=speed,
        interval=interval,
        stay=stay,
        gyro=gyro,
        accel=accel,
        seed=seed,
        rate=rate,
        earth=earth,
        align=align,
        final_stay=final_stay,
        vibration=vibration,
        a_peak=a_peak,
        uniform=uniform,
        residuals=residuals,
        warm_up=warm_up,
    ).run()


def _keywords(scenario: Scenario, overrides: dict) -> dict:
    kw = dict(scenario)
    kw["rate"] = kw.pop("rate_hz")
    return {**kw, **overrides}


def simulate_scenario(scenario: Scenario, earth: Earth | None = None, **overrides) -> SimRun:
    """``simulate`` of a ``Scenario`` (``overrides`` take its richer values)."""
    return simulate(earth=earth, **_keywords(scenario, overrides))


def simulate_scenario_chunks(
    scenario: Scenario, earth: Earth | None = None, chunk: int = CHUNK, **overrides
) -> SimChunks:
    """``simulate_chunks`` of a ``Scenario`` (``overrides`` take its richer values)."""
    return simulate_chunks(earth=earth, chunk=chunk, **_keywords(scenario, overrides))
