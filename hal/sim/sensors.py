"""Error models of the inertial sensors, per axis, seeded and reproducible.

A triad's output, from the ideal signal x (n,3) (specific force m/s² or body rate
rad/s, body axes) and the platform's vibration v (n,3, same units):

    u = (I + diag(scale_factor) + misalignment) (x + v) + g_sensitivity f
    y = lowpass_bandwidth(u + white noise) + bias + bias_gm(t) + bias_rw(t)
        + tempco warm_up (1 - exp(-t / warm_up_tau))
    y = quantise(clip(y, ±range), resolution)

with f (n,3) the specific force the triad feels (a gyro's g-sensitivity; zero for an
accelerometer) and the last bias term the drift of a sensor that warms by
``warm_up`` kelvin after it is switched on at t = 0 (zero by default: a unit warmed
up before the survey).

The white noise enters ahead of the sensor's output filter (continuous white
noise through the first-order filter, sampled exactly), so its spectrum is
band-limited like the real sensor's, its variance is N^2 pi f_c, and its
low-frequency density (the angle or velocity random walk) is ``noise_density``
whatever the bandwidth, as long as the bandwidth is well below the Nyquist
frequency: the output is point-sampled, so the band above Nyquist folds back and
raises the density by sqrt(pi f_c dt (1 + a) / (1 - a)), a = exp(-2 pi f_c dt):
0.3 % for the fog at 500 Hz, 4 % for the mems presets at 500 Hz, 20 % at 200 Hz
(a digital chip's decimation filter would not alias so). The signal's low-pass
is the first-order response at ``bandwidth`` Hz discretised exactly for an input
linear between samples.
Every random term draws from its own generator, keyed by (seed, sensor, term),
so switching one term off leaves the others' realisations unchanged: the
error-budget study can add terms one at a time.

A preset is one instrument of its class (``ins.imupresets``, where its figures and
their sources are): its description (``ins.imu.SensorSpec``, docs/imu.md) and the
unit's constant bias, scale factors and misalignments, fixed numbers within the
class's bounds; ``SensorModel.of`` makes the model of it. ``SensorModel.spec()``
reads the class off any model, and ``SensorModel.from_spec`` draws an instrument
from a description, such as an IMU TOML written by ``insd calibrate noise``
(``sensor_model`` takes a preset name or such a file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hal.imufile import is_spec_file, load_spec
from ins import imupresets
from ins.imu import DEG, ImuSpec, SensorSpec
from ins.imupresets import Preset

from .signal import AR1, LowPass

# Term keys for the per-term random streams (stable: changing them changes runs).
_STREAM = {"noise": 1, "bias_gm": 2, "bias_rw": 3, "residuals": 4, "turn_on": 5}
TERMS = (
    "bias",
    "bias_rw",
    "bias_gm",
    "noise",
    "scale_factor",
    "misalignment",
    "bandwidth",
    "resolution",
    "range",
    "g_sensitivity",
    "thermal",
)


def _vec3(v) -> np.ndarray:
    a = np.broadcast_to(np.asarray(v, dtype=float), (3,)).copy()
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class SensorModel:
    """One triad's errors, SI units of its quantity q (m/s² or rad/s), per axis.

    ``bias`` (3,) q: constant. ``bias_rw`` (3,) q/√s: random walk of the bias
    (rate random walk), from 0. ``bias_gm_sigma`` (3,) q and ``bias_gm_tau`` s:
    first-order Gauss-Markov bias instability, starting at 0 (the constant bias is
    the value at turn-on) and wandering with that steady-state sigma.
    ``noise_density`` (3,) q/√Hz: white noise (ARW/VRW coefficient). ``bias_gm_tau``
    may be per axis (3,).
    ``scale_factor`` (3,) fractional error. ``misalignment`` (3,3) rad, small,
    off-diagonal: row i is axis i's sensitivity to the other axes. ``bandwidth`` Hz
    or None: first-order -3 dB frequency. ``resolution`` q or None: quantisation
    step. ``range`` q or None: saturation at ±range. ``g_sensitivity`` (3,3) q per
    m/s², a gyro's: row i is axis i's output per unit of specific force on each body
    axis. ``tempco`` (3,) q/K: the bias's temperature coefficient, and ``warm_up`` K,
    ``warm_up_tau`` s: the sensor warms by ``warm_up`` after switch-on, first order.
    """

    name: str = "custom"
    bias: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    bias_rw: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    bias_gm_sigma: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    bias_gm_tau: float | np.ndarray = 100.0
    noise_density: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    scale_factor: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    misalignment: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    bandwidth: float | None = None
    resolution: float | None = None
    range: float | None = None
    g_sensitivity: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    tempco: np.ndarray = field(default_factory=lambda: _vec3(0.0))
    warm_up: float = 0.0
    warm_up_tau: float = 600.0

    def __post_init__(self) -> None:
        g = np.array(self.g_sensitivity, dtype=float).reshape(3, 3)
        g.flags.writeable = False
        object.__setattr__(self, "g_sensitivity", g)
        if not (self.warm_up_tau > 0 and math.isfinite(self.warm_up)):
            raise ValueError(f"sensor {self.name}: warm_up finite and warm_up_tau > 0")
        for name in (
            "bias",
            "bias_rw",
            "bias_gm_sigma",
            "noise_density",
            "scale_factor",
            "tempco",
        ):
            object.__setattr__(self, name, _vec3(getattr(self, name)))
        m = np.array(self.misalignment, dtype=float).reshape(3, 3)
        np.fill_diagonal(m, 0.0)  # the diagonal is the scale factor's
        object.__setattr__(self, "misalignment", m)
        for name in ("bandwidth", "resolution", "range"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"sensor {self.name}: {name} must be > 0 or None, got {v}")
        tau = np.asarray(self.bias_gm_tau, dtype=float)
        if tau.ndim:
            tau = _vec3(tau)
            object.__setattr__(self, "bias_gm_tau", float(tau[0]) if np.all(tau == tau[0]) else tau)
        if not np.all(tau > 0):
            raise ValueError(f"sensor {self.name}: bias_gm_tau must be > 0")

    # ------------------------------------------------------------ the description
    def spec(self) -> SensorSpec:
        """This triad's class as an IMU description (docs/imu.md): the constant bias's
        largest axis stands for the turn-on bias 1-sigma, the largest scale-factor and
        misalignment residuals for their bounds (as ``drawn`` reads them)."""
        opt = {k: getattr(self, k) for k in ("range", "resolution", "bandwidth")}
        tau = np.broadcast_to(np.asarray(self.bias_gm_tau, float), (3,)).tolist()
        return SensorSpec(
            noise_density=tuple(self.noise_density),
            bias_instability=tuple(self.bias_gm_sigma),
            bias_tau=tau if np.any(self.bias_gm_sigma) else None,  # none without a wander
            rate_random_walk=tuple(self.bias_rw),
            turn_on_bias=float(np.max(np.abs(self.bias))),
            scale_factor=float(np.max(np.abs(self.scale_factor))),
            misalignment=float(np.max(np.abs(self.misalignment))),
            **{k: v for k, v in opt.items() if v is not None},
        )

    @classmethod
    def from_spec(
        cls, spec: SensorSpec, seed=0, stream: int = 0, name: str = "custom"
    ) -> SensorModel:
        """One instrument of the class ``spec`` describes, keyed by ``seed`` and
        ``stream``: its constant bias drawn normal with the turn-on 1-sigma, its
        scale-factor and misalignment residuals uniform within their bounds; the
        noise, wander, range, resolution and bandwidth as described."""
        rng = np.random.default_rng(
            np.random.SeedSequence(seed, spawn_key=(stream, _STREAM["turn_on"]))
        )
        bias = rng.standard_normal(3) * np.asarray(spec.turn_on_bias)
        base = cls._unit(
            spec, name, bias, max(spec.scale_factor), np.full((3, 3), max(spec.misalignment))
        )
        return replace(base.drawn(seed, stream), name=name)

    @classmethod
    def of(cls, preset: Preset) -> SensorModel:
        """The instrument of a preset (``ins.imupresets``): its description's noise,
        wander, range, resolution and bandwidth, and the unit's own constant bias,
        scale-factor and misalignment residuals."""
        unit = cls._unit(
            preset.spec, preset.name, preset.bias, preset.scale_factor, preset.misalignment
        )
        return replace(unit, g_sensitivity=preset.g_sensitivity, tempco=preset.tempco)

    @classmethod
    def _unit(cls, spec: SensorSpec, name: str, bias, scale_factor, misalignment) -> SensorModel:
        """A unit of the class ``spec`` with these constant errors."""
        return cls(
            name=name,
            bias=bias,
            bias_rw=spec.rate_random_walk,
            bias_gm_sigma=spec.bias_instability,
            bias_gm_tau=spec.tau(),
            noise_density=spec.noise_density,
            scale_factor=scale_factor,
            misalignment=misalignment,
            bandwidth=spec.bandwidth,
            resolution=None if spec.resolution is None else min(spec.resolution),
            range=None if spec.range is None else min(spec.range),
        )

    def without(self, *terms: str) -> SensorModel:
        """A copy with the named error terms (see ``TERMS``) switched off."""
        off = {}
        for t in terms:
            if t not in TERMS:
                raise ValueError(f"unknown sensor error term {t!r} (known: {TERMS})")
            if t == "bias_gm":
                off["bias_gm_sigma"] = 0.0
            elif t in ("misalignment", "g_sensitivity"):
                off[t] = np.zeros((3, 3))
            elif t == "thermal":
                off["warm_up"] = 0.0
            elif t in ("bandwidth", "resolution", "range"):
                off[t] = None
            elif t == "noise":
                off["noise_density"] = 0.0
            else:
                off[t] = 0.0
        return replace(self, name=f"{self.name}-{'-'.join(terms)}" if terms else self.name, **off)

    def drawn(self, seed, stream: int = 0) -> SensorModel:
        """One instrument of this kind: a copy whose scale-factor and misalignment
        residuals are drawn uniformly within +- the largest of this model's own values
        of each (the presets' values stand for their calibration bounds, e.g. <=0.1%,
        <=0.5 mrad). Keyed by ``seed`` and ``stream``; the other terms are kept."""
        ss = np.random.SeedSequence(seed, spawn_key=(stream, _STREAM["residuals"]))
        rng = np.random.default_rng(ss)
        sf = float(np.max(np.abs(self.scale_factor)))
        mb = float(np.max(np.abs(self.misalignment)))
        scale = rng.uniform(-sf, sf, 3)
        mis = rng.uniform(-mb, mb, (3, 3))
        return replace(self, name=f"{self.name}~{seed}", scale_factor=scale, misalignment=mis)

    def only(self, *terms: str) -> SensorModel:
        """A copy with only the named error terms left on (e.g. ``only("bias")``)."""
        for t in terms:
            if t not in TERMS:
                raise ValueError(f"unknown sensor error term {t!r} (known: {TERMS})")
        m = self.without(*(t for t in TERMS if t not in terms))
        return replace(m, name=f"{self.name}[{','.join(terms)}]")

    def apply(
        self,
        x: np.ndarray,
        rate: float,
        seed: int | None = 0,
        stream: int = 0,
        vibration: np.ndarray | None = None,
        force: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sensor output (n,3) from the ideal signal ``x`` (n,3) sampled at ``rate``
        Hz, and the number of saturated samples per axis (3,). ``stream`` keys this
        sensor's random draws apart from other sensors of the same ``seed``; ``force``
        (n,3) m/s² the specific force on a g-sensitive triad. The whole signal at
        once: ``stream()`` takes it piece by piece."""
        return self.stream(rate, seed, stream)(x, vibration, force)

    def stream(self, rate: float, seed: int | None = 0, stream: int = 0) -> SensorStream:
        """This triad's output over successive pieces of its input (``SensorStream``):
        the pieces' outputs concatenated are ``apply`` over the whole, bit for bit."""
        return SensorStream(self, rate, seed, stream)


class SensorStream:
    """One triad's output (``SensorModel``'s error model) over successive pieces of
    its ideal input, n samples at a time: every random stream and every filter (the
    output low-pass, the noise's AR(1), the Gauss-Markov and random-walk biases)
    carries its state from one piece to the next, so the pieces' outputs
    concatenated are the whole signal's output bit for bit, for any piece lengths.
    ``saturated`` (3,) counts the clipped samples of all pieces so far."""

    def __init__(
        self, model: SensorModel, rate: float, seed: int | None = 0, stream: int = 0
    ) -> None:
        self.model = m = model
        self.dt = dt = 1.0 / rate

        def rng(term: str) -> np.random.Generator:
            return np.random.default_rng(
                np.random.SeedSequence(seed, spawn_key=(stream, _STREAM[term]))
            )

        mix = np.eye(3) + np.diag(m.scale_factor) + m.misalignment
        self._mix = mix.T if np.any(mix != np.eye(3)) else None
        self._lowpass = None
        if m.bandwidth is not None:
            wdt = 2.0 * math.pi * m.bandwidth * dt
            a = math.exp(-wdt)
            self._lowpass = LowPass(a, (1.0 - a) / wdt)
        self._bias = m.bias if np.any(m.bias) else None
        self._noise = None
        if np.any(m.noise_density):
            self._noise = rng("noise")
            if m.bandwidth is None:
                self._noise_k = m.noise_density / math.sqrt(dt)
            else:
                # continuous white noise through the sensor's filter, sampled
                # exactly: AR(1) with stationary variance N^2 pi f_c, started in it
                sig = m.noise_density * math.sqrt(math.pi * m.bandwidth)
                self._noise_k0, self._noise_k = sig, sig * math.sqrt(1.0 - a * a)
                self._noise_ar = AR1(a)
        self._gm = None
        if np.any(m.bias_gm_sigma):
            self._gm = rng("bias_gm")
            taus = np.broadcast_to(np.asarray(m.bias_gm_tau, float), (3,))
            phis = np.exp(-dt / taus)
            self._gm_k = m.bias_gm_sigma * np.sqrt(1.0 - phis * phis)
            if np.ndim(m.bias_gm_tau) == 0:
                self._gm_ar = [AR1(math.exp(-dt / m.bias_gm_tau))]
            else:  # a correlation time per axis
                self._gm_ar = [AR1(float(phis[k]), 1) for k in range(3)]
        self._rw = None
        if np.any(m.bias_rw):
            self._rw = rng("bias_rw")
            self._rw_k = m.bias_rw * math.sqrt(dt)
            self._rw_last = np.zeros(3)  # the walk at the last sample
        self._g = m.g_sensitivity.T if np.any(m.g_sensitivity) else None
        self._warm = m.tempco * m.warm_up if m.warm_up and np.any(m.tempco) else None
        self._i = 0  # samples so far
        self.first = True  # the next sample is the survey's first
        self.saturated = np.zeros(3, dtype=np.int64)

    @property
    def needs_force(self) -> bool:
        """Whether the output depends on the specific force (a g-sensitive gyro)."""
        return self._g is not None

    def __call__(
        self, x: np.ndarray, vibration: np.ndarray | None = None, force: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Output (n,3) for the next n samples of the ideal signal ``x`` (n,3), plus
        the platform's ``vibration`` (n,3) or None, and this piece's saturated
        samples per axis (3,). ``force`` (n,3) m/s²: the specific force on the triad,
        for a g-sensitive one (``needs_force``; None: the term left out)."""
        x = np.asarray(x, dtype=float)
        n, m = len(x), self.model
        first = self.first and n > 0
        u = x if vibration is None else x + vibration
        if self._mix is not None:
            # numpy takes one row as a vector-matrix product (another BLAS routine,
            # other roundings): a lone sample goes through as two rows
            u = u @ self._mix if n != 1 else (np.vstack([u, u]) @ self._mix)[:1]
        if self._g is not None and force is not None:
            u = u + np.asarray(force, dtype=float) @ self._g
        if self._lowpass is not None:
            u = self._lowpass(u)
        y = u + self._bias if self._bias is not None else u.copy()
        if self._noise is not None:
            w = self._noise.standard_normal((n, 3))
            if m.bandwidth is None:
                y += w * self._noise_k
            else:
                if first:
                    w[1:] *= self._noise_k
                    w[0] *= self._noise_k0
                else:
                    w *= self._noise_k
                y += self._noise_ar(w)
        if self._gm is not None:
            w = self._gm.standard_normal((n, 3)) * self._gm_k
            if first:
                w[0] = 0.0  # starts at the turn-on bias
            if len(self._gm_ar) == 1:
                y += self._gm_ar[0](w)
            else:
                for k, ar in enumerate(self._gm_ar):
                    y[:, k] += ar(w[:, k : k + 1])[:, 0]
        if self._rw is not None:
            w = self._rw.standard_normal((n, 3)) * self._rw_k
            if first:
                w[0] = 0.0
            elif n:
                w[0] += self._rw_last  # the sum runs on: cumsum adds in the same order
            walk = np.cumsum(w, axis=0)
            if n:
                self._rw_last = walk[-1].copy()
            y += walk
        if self._warm is not None:
            t = (self._i + np.arange(n)) * self.dt
            y += np.outer(-np.expm1(-t / m.warm_up_tau), self._warm)
        self._i += n
        saturated = np.zeros(3, dtype=np.int64)
        if m.range is not None:
            saturated = np.count_nonzero(np.abs(y) > m.range, axis=0)
            np.clip(y, -m.range, m.range, out=y)
        if m.resolution is not None:
            y = np.round(y / m.resolution) * m.resolution
        self.first = self.first and n == 0
        self.saturated = self.saturated + saturated
        return y, saturated


@dataclass(frozen=True)
class Vibration:
    """Road vibration of the trailer on asphalt: band-limited Gaussian specific
    force (``accel_rms``, m/s², x y z) and angular rate (``gyro_rms``, rad/s, about
    x y z), flat between ``band`` Hz, at ``ref_speed`` m/s; the rms scales as
    (speed/ref_speed)**``exponent`` and is exactly zero at rest.

    The band is white noise through a band-pass FIR filter (``VibrationStream``),
    so the road is made sample after sample, a survey of any length in bounded
    memory: ``VIBRATION_FIR_S`` s of taps (an ideal band-pass windowed by a Hann
    window), flat within 0.01 dB inside the band, its edges falling off over
    0.25 Hz (-48 dB at 2.8 Hz, -64 dB at 40.5 Hz for the defaults at 500 Hz), its
    taps scaled to unit power so the band has unit variance before ``rms``.

    Defaults (the paper gives no spectrum): a small-wheeled trailer at walking
    pace on asphalt, 3-40 Hz (tyre, axle and frame modes), 0.03 G vertical and
    0.01 G horizontal, 1 °/s in roll and pitch, 0.3 °/s in yaw; plausible orders of
    magnitude for a light trailer, to be replaced by a measured spectrum.

    It is added to the sensors' inputs, not to the truth: a zero-mean jitter
    (nothing below ``band[0]`` but the filter's edge) that the trajectory does not
    follow, and the specific force is not made kinematically consistent with the
    angular jitter (its gravity projection, about g x 0.02° = 3e-3 m/s² rms at
    10 Hz, is left out; it is as zero-mean as the jitter itself).
    """

    accel_rms: tuple[float, float, float] = (0.1, 0.1, 0.3)
    gyro_rms: tuple[float, float, float] = (1.0 * DEG, 1.0 * DEG, 0.3 * DEG)
    band: tuple[float, float] = (3.0, 40.0)
    ref_speed: float = 1.4
    exponent: float = 1.0

    def generate(
        self, speed: np.ndarray, rate: float, seed: int | None = 0, stream: int = 2
    ) -> tuple[np.ndarray, np.ndarray]:
        """(specific force (n,3) m/s², angular rate (n,3) rad/s) for the along-route
        ``speed`` (n,) m/s sampled at ``rate`` Hz; the whole survey at once,
        ``stream()`` makes it piece by piece."""
        return self.stream(rate, seed, stream)(speed)

    def stream(self, rate: float, seed: int | None = 0, stream: int = 2) -> VibrationStream:
        """This road's vibration over successive pieces of a survey
        (``VibrationStream``), keyed by ``seed`` and ``stream``."""
        return VibrationStream(self, rate, seed, stream)


VIBRATION_FIR_S = 8.0  # s, length of the road's band-pass filter (0.125 Hz resolution)


class VibrationStream:
    """A ``Vibration`` made piece by piece: white noise (one draw per sample, six
    channels, from the generator keyed by (seed, stream)) through the band-pass FIR,
    in blocks of a fixed length by overlap-save FFT convolution; each call takes
    the next samples' speeds and returns their vibration. The blocks do not depend
    on the pieces asked for, so any split of a survey gives the same bits. The
    filter's history before the first sample is drawn too: the road is stationary
    from the start."""

    def __init__(self, vib: Vibration, rate: float, seed: int | None = 0, stream: int = 2) -> None:
        self.vib = vib
        taps = 1 << max(4, math.ceil(math.log2(VIBRATION_FIR_S * rate)))
        f = np.fft.rfftfreq(taps, 1.0 / rate)
        ideal = ((f >= vib.band[0]) & (f <= vib.band[1])).astype(float)
        h = np.roll(np.fft.irfft(ideal, taps), taps // 2) * np.hanning(taps + 1)[:-1]
        power = float(h @ h)
        if power > 0:  # zero: the band lies beyond the Nyquist frequency, no vibration
            h /= math.sqrt(power)
        self._taps, self._size = taps, 8 * taps  # FFT length of a block
        self._H = np.fft.rfft(h, self._size)[:, None]
        self._rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream, 0)))
        self._history = self._rng.standard_normal((taps - 1, 6))
        self._block, self._pos = np.empty((0, 6)), 0
        self._rms = np.concatenate([vib.accel_rms, vib.gyro_rms])

    def _next_block(self) -> np.ndarray:
        """The next size - taps + 1 samples of the band (unit variance, six channels)."""
        x = np.concatenate(
            [self._history, self._rng.standard_normal((self._size - self._taps + 1, 6))]
        )
        self._history = x[len(x) - self._taps + 1 :].copy()
        y = np.fft.irfft(np.fft.rfft(x, axis=0) * self._H, self._size, axis=0)
        return y[self._taps - 1 :]

    def __call__(self, speed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(specific force (n,3) m/s², angular rate (n,3) rad/s) of the next n samples,
        their along-route ``speed`` (n,) m/s."""
        vib = self.vib
        speed = np.asarray(speed, dtype=float)
        n = len(speed)
        env = (np.abs(speed) / vib.ref_speed) ** vib.exponent
        env[speed == 0.0] = 0.0
        band = np.empty((n, 6))
        i = 0
        while i < n:
            if self._pos == len(self._block):
                self._block, self._pos = self._next_block(), 0
            k = min(n - i, len(self._block) - self._pos)
            band[i : i + k] = self._block[self._pos : self._pos + k]
            i, self._pos = i + k, self._pos + k
        out = band * self._rms * env[:, None]
        return out[:, :3], out[:, 3:]


# The presets: one instrument each, of the figures of ins.imupresets (their sources are
# there), as sensor models.


def ja5v() -> SensorModel:
    """The paper's JA-5V servo accelerometer triad (``ins.imupresets.JA5V``)."""
    return SensorModel.of(imupresets.JA5V)


def fog() -> SensorModel:
    """The paper's JG-35FD fiber-optic gyro triad (``ins.imupresets.FOG``)."""
    return SensorModel.of(imupresets.FOG)


def vibration_gyro() -> SensorModel:
    """The paper's ENV-05A vibrating gyro triad (``ins.imupresets.VIBRATION_GYRO``)."""
    return SensorModel.of(imupresets.VIBRATION_GYRO)


def mems_accel() -> SensorModel:
    """A consumer MEMS accelerometer triad, BMI160 / ICM-20602 class
    (``ins.imupresets.MEMS_ACCEL``)."""
    return SensorModel.of(imupresets.MEMS_ACCEL)


def mems_gyro() -> SensorModel:
    """A consumer MEMS gyro triad, BMI160 / ICM-20602 class (``ins.imupresets.MEMS_GYRO``)."""
    return SensorModel.of(imupresets.MEMS_GYRO)


def tactical_accel() -> SensorModel:
    """A tactical-grade accelerometer triad, STIM300 class
    (``ins.imupresets.TACTICAL_ACCEL``)."""
    return SensorModel.of(imupresets.TACTICAL_ACCEL)


def tactical_gyro() -> SensorModel:
    """A tactical-grade gyro triad, 1 deg/h class (``ins.imupresets.TACTICAL_GYRO``)."""
    return SensorModel.of(imupresets.TACTICAL_GYRO)


def perfect(name: str = "perfect") -> SensorModel:
    """No errors at all: the output is the ideal signal, bit for bit."""
    return SensorModel(name=name)


ACCEL_PRESETS = {"ja5v": ja5v, "mems": mems_accel, "tactical": tactical_accel, "perfect": perfect}
GYRO_PRESETS = {
    "fog": fog,
    "vibration": vibration_gyro,
    "mems": mems_gyro,
    "tactical": tactical_gyro,
    "perfect": perfect,
}


PRESETS = {"accel": ACCEL_PRESETS, "gyro": GYRO_PRESETS}
_WHAT = {"accel": "accelerometer", "gyro": "gyro"}


def accel_model(model="ja5v", seed=0) -> SensorModel:
    """An accelerometer model from a preset name, an IMU TOML file (an instrument
    drawn from its ``[imu.accel]`` by ``seed``) or a SensorModel (as is)."""
    return sensor_model(model, "accel", seed)


def gyro_model(model="fog", seed=0) -> SensorModel:
    """A gyro model from a preset name, an IMU TOML file (``[imu.gyro]``, drawn by
    ``seed``) or a SensorModel (as is)."""
    return sensor_model(model, "gyro", seed)


def sensor_model(model, kind: str, seed=0) -> SensorModel:
    """The ``kind`` ("accel" or "gyro") triad from a preset name, an IMU TOML file or
    a SensorModel; ValueError naming what is wrong."""
    if isinstance(model, SensorModel):
        return model
    if model is None:
        return perfect()
    if is_spec_file(model):
        spec = load_spec(model)
        stream = 0 if kind == "accel" else 1  # hal.sim's ACCEL_STREAM, GYRO_STREAM
        return SensorModel.from_spec(getattr(spec, kind), seed, stream, name=f"{Path(model).stem}")
    presets = PRESETS[kind]
    try:
        return presets[str(model)]()
    except KeyError:
        raise ValueError(
            f"unknown {_WHAT[kind]} preset {model!r} (have: {sorted(presets)})"
        ) from None


def imu_spec(accel, gyro, name: str | None = None) -> ImuSpec:
    """The description of two triads, each a SensorModel, a preset name or an IMU
    file (what the navigator is told when it navigates a simulated survey)."""

    def one(m, kind):
        if is_spec_file(m):
            return getattr(load_spec(m), kind)
        return sensor_model(m, kind).spec()

    a, g = one(accel, "accel"), one(gyro, "gyro")
    if name is None:
        name = "+".join(str(getattr(m, "name", m)) for m in (accel, gyro))
    return ImuSpec(name=name, accel=a, gyro=g)
