"""Measure an IMU's noise from a recording of the box standing still (1 to 12 hours).

    samples = load_samples("still.csv")         # (n, 7): t s, f m/s^2 (3), w rad/s (3), body axes
    fit = analyse(samples)                      # Allan deviation and fitted terms, per channel
    print(fit.summary())
    text = fit.to_toml("box-17", base="mems")   # the IMU description of docs/imu.md
    plot(fit, "allan.png")

Per channel (ax ay az in m/s^2, gx gy gz in rad/s, body axes) the overlapping Allan
deviation is computed by allantools at octave taus anchored at 1 s (..., 0.5, 1, 2,
4, ... s, from one sample to a quarter of the record), and the model

    sigma^2(tau) = N^2 / tau + q^2 g(tau / T) + K^2 tau / 3

is fitted by weighted least squares on log sigma from ``tau_min`` (1 s) up: white
noise N (the -1/2 slope, sigma(1 s) = N), a first-order Gauss-Markov bias wander of
sigma q and correlation time T (bias instability; its Allan variance g, IEEE 952
annex C, rises as a rate random walk below T, peaks at 0.617 q at tau = 1.89 T, falls
as white noise beyond), and a rate random walk K (the +1/2 slope, sigma = K sqrt(tau/3)).
Each point is weighted by its equivalent degrees of freedom; the uncertainty of each
term is the scatter of the same fit over recordings simulated from the fitted model
(a parametric bootstrap). See docs/imu.md for the reasons (a whole-model fit rather
than tangent lines, the bootstrap rather than the fit's covariance) and which terms
a short recording cannot show.

A term is reported only where the data show it: where it carries at least half of the
Allan variance at some fitted tau, with a 1-sigma uncertainty under 50 %, and, for
the bias instability and the rate random walk, from at least 20 minutes of data;
otherwise it is "not determined", with the reason and, where the data give one, an
upper bound. A recording with NaN or infinite samples, gaps or a clock going back, or
a box that moved is refused with a message saying where.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from daq.record.tables import SAMPLE_COLUMNS, TableError, read_samples
from hal.frames import DEFAULT_RATE_HZ
from hal.tomlfile import TomlFileError, read_toml
from ins.earth import G0

CHANNELS = SAMPLE_COLUMNS[1:]  # ax ay az gx gy gz
SENSORS = {"accel": CHANNELS[:3], "gyro": CHANNELS[3:]}
UNITS = {"accel": "m/s^2", "gyro": "rad/s"}

DEG = math.pi / 180.0
UG = 1e-6 * G0  # m/s^2 per microgravity
DEG_H = DEG / 3600.0  # rad/s per deg/h

MIN_SECONDS = 120.0  # below this not even the white noise has taus to be fitted on
MIN_BIAS_SECONDS = 20 * 60.0  # bias instability and rate random walk need at least this
STOP_RATIO = 4  # largest tau = record / 4 (Stable32's stop ratio for the overlapping ADEV)
DOMINANT = 0.5  # a term is seen where it carries this share of the Allan variance
MAX_REL_SIGMA = 0.5  # a term known worse than this (1 sigma) is not determined
MAX_REL_SIGMA_TAU = 1.0  # the same for the correlation time (sigma of its logarithm)
BOUND_CI = 0.99  # the confidence of the upper bounds given for terms not determined
MIN_EDF = 2.0  # points with fewer degrees of freedom cannot show a term on their own
FLOOR_FACTOR = math.sqrt(2.0 * math.log(2.0) / math.pi)  # IEEE 952 flicker floor, 0.664 B
# The Gauss-Markov term's Allan deviation peaks at tau = GM_PEAK_X T, at GM_PEAK q
# (the maximum of sqrt(g(x)), g below; found numerically).
GM_PEAK_X, GM_PEAK = 1.8926, 0.61736
# Motion detector: means of WINDOW_S windows; a change between neighbours beyond
# MOVE_SIGMAS robust sigmas, or a window whose scatter is STD_RATIO times the usual, moved.
WINDOW_S, MOVE_SIGMAS, STD_RATIO = 1.0, 8.0, 3.0

TERMS = ("noise_density", "bias_instability", "bias_tau", "rate_random_walk")
NOT_MEASURABLE = (
    "turn_on_bias",
    "scale_factor",
    "misalignment",
    "range",
    "resolution",
    "bandwidth",
)
SENSOR_NAMES = {"accel": "accelerometers", "gyro": "gyros"}


class NoiseCalError(ValueError):
    """A recording that cannot be analysed; the message says why and where."""


@dataclass(frozen=True)
class Term:
    """One fitted noise term of one channel.

    ``value`` in the term's SI unit (see ``ChannelFit``) or None when not
    determined; ``rel_sigma`` its 1-sigma relative uncertainty (0.05 = 5 %);
    ``reason`` why it is not determined (empty when it is); ``upper`` an upper bound
    the data set on it when not determined (None when they set none); ``tau`` s, the
    tau at which it carries the largest share of the Allan variance.
    """

    value: float | None
    rel_sigma: float | None = None
    reason: str = ""
    upper: float | None = None
    tau: float | None = None

    @property
    def determined(self) -> bool:
        return self.value is not None


@dataclass(frozen=True)
class ChannelFit:
    """The Allan deviation of one channel and the terms fitted to it.

    Units: q is m/s^2 for the accelerometers (ax ay az), rad/s for the gyros
    (gx gy gz). ``taus`` s; ``adev`` q, with ``adev_lo``/``adev_hi`` its 1-sigma
    (68 %) chi-square interval from ``edf``, the equivalent degrees of freedom
    (Greenhall's, for the noise type the fitted model has at each tau); ``fitted``
    marks the taus the model was fitted on. Terms: ``noise_density`` q/sqrt(Hz) (N,
    angle / velocity random walk), ``bias_instability`` q (the Gauss-Markov sigma),
    ``bias_tau`` s (its correlation time), ``rate_random_walk`` q/sqrt(s) (K).
    ``params`` (N, q, T, K) are the fitted model's values, determined or not (what
    the plotted model uses). ``floor``/``floor_tau``: the fitted model's minimum
    and its tau when it lies inside the fitted taus (a datasheet's "bias
    instability" is floor / 0.664 in IEEE 952's reading), else None.
    ``chi2`` the fit's reduced chi-square.
    """

    channel: str
    sensor: str
    taus: np.ndarray
    adev: np.ndarray
    adev_lo: np.ndarray
    adev_hi: np.ndarray
    edf: np.ndarray
    fitted: np.ndarray
    noise_density: Term
    bias_instability: Term
    bias_tau: Term
    rate_random_walk: Term
    params: tuple[float, float, float, float]
    floor: float | None
    floor_tau: float | None
    chi2: float

    @property
    def unit(self) -> str:
        return UNITS[self.sensor]

    def term(self, name: str) -> Term:
        return getattr(self, name)

    def model(self, tau, parts: str = "all") -> np.ndarray:
        """The fitted Allan deviation (q) at ``tau`` (s): ``parts`` "all", or one
        term alone: "white", "gm" or "rrw"."""
        tau = np.asarray(tau, dtype=float)
        n, q, t, k = self.params
        var = {
            "white": n * n / tau,
            "gm": q * q * _gm(tau / t),
            "rrw": k * k * tau / 3.0,
        }
        if parts == "all":
            return np.sqrt(var["white"] + var["gm"] + var["rrw"])
        return np.sqrt(var[parts])


@dataclass(frozen=True)
class NoiseFit:
    """The six channels' fits of one standstill recording: ``rate_hz`` Hz,
    ``duration_s`` s of ``n_samples`` samples, fitted from ``tau_min`` s;
    ``notes`` what limits the result (a short record, ...)."""

    rate_hz: float
    duration_s: float
    n_samples: int
    tau_min: float
    channels: tuple[ChannelFit, ...]
    notes: tuple[str, ...] = field(default=())

    def channel(self, name: str) -> ChannelFit:
        return self.channels[CHANNELS.index(name)]

    def sensor(self, sensor: str) -> tuple[ChannelFit, ...]:
        return tuple(self.channel(c) for c in SENSORS[sensor])

    def summary(self) -> str:
        """One line per channel in the datasheets' units, then what was not
        determined and why, for a terminal."""
        lines = _describe(self).split("\n")
        missing: dict[str, list[str]] = {}
        for c in self.channels:
            parts = [c.channel]
            for name in TERMS:
                t = c.term(name)
                label = _LABEL[c.sensor][name]
                if t.determined:
                    v, unit = _datasheet(c.sensor, name, t.value)
                    parts.append(f"{label} {_sig(v)} {unit} ±{_pct(t.rel_sigma)}")
                else:
                    parts.append(f"{label} not determined")
                    missing.setdefault(f"{name}: {t.reason}", []).append(c.channel)
            lines.append("  ".join(parts))
        lines += [f"not determined on {' '.join(ch)}, {r}" for r, ch in missing.items()]
        lines += [f"note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_toml(self, name: str, base=None) -> str:
        """The IMU description (docs/imu.md) with the fitted figures, each followed
        by a comment in the datasheet's units with its 1-sigma uncertainty.

        Turn-on bias, scale factor, misalignment, range, resolution and bandwidth
        cannot be measured from a standstill: they come from ``base`` when given
        (an IMU TOML path, its parsed table, or a preset name of
        ``hal.sim.sensors``), else they are left out. A term not determined on some
        axis takes the base's value there, or is left out (commented) without one.
        """
        base_tables = _base_tables(base)
        origin = _base_origin(base)
        out = [
            "# IMU description measured from a standstill recording (insd calibrate noise):",
            *(f"# {line}" for line in (_describe(self) + ".").split("\n")),
            "# Each value is followed by its datasheet units and its 1-sigma uncertainty.",
        ]
        if base_tables:
            given = [s for s in ("accel", "gyro") if base_tables.get(s)]
            who = "" if len(given) == 2 else f" for the {SENSOR_NAMES[given[0]]}"
            out.append(
                "# Not measurable from a standstill, taken from the base "
                f"{origin}{who} where it has them: {', '.join(NOT_MEASURABLE)}"
                + ("." if len(given) == 2 else ";")
            )
            if len(given) < 2:
                other = SENSOR_NAMES["gyro" if given == ["accel"] else "accel"]
                out.append(
                    f"# the {other}' figures are left out (the base has none): add them "
                    "from the datasheet."
                )
        else:
            out.append(
                f"# Not measurable from a standstill and left out: {', '.join(NOT_MEASURABLE)};"
            )
            out.append("# add them from the datasheet.")
        out += ["", "[imu]", f"name = {json.dumps(name)}", f"rate_hz = {_num(self.rate_hz)}"]
        for sensor in ("accel", "gyro"):
            fits = self.sensor(sensor)
            b = base_tables.get(sensor, {})
            out += ["", f"[imu.{sensor}]  # {UNITS[sensor]}"]
            for term in TERMS:
                out += _toml_term(sensor, term, fits, b, origin)
            for key in NOT_MEASURABLE:
                if key in b:
                    out.append(f"{key} = {_value(b[key])}  # from the base {origin}")
        return "\n".join(out) + "\n"


def analyse(
    samples,
    rate_hz: float | None = None,
    *,
    tau_min: float = 1.0,
    min_bias_seconds: float = MIN_BIAS_SECONDS,
) -> NoiseFit:
    """Allan deviation and noise terms of a standstill recording.

    ``samples`` (n, 7): t (s), specific force (3, m/s^2), angular rate (3, rad/s),
    body axes, evenly sampled; ``rate_hz`` the sample rate (None: from the time
    column, which it must then agree with to 1 %). ``tau_min`` s: the shortest tau
    fitted (the sensor's output filter and quantisation bend the curve below about
    1 s). Bias instability and rate random walk are not determined from less than
    ``min_bias_seconds`` of data. Raises ``NoiseCalError`` for NaN or infinite
    samples, a clock that goes back or has gaps, a record under 2 minutes, or a box
    that moved.
    """
    _require("allantools", "scipy")
    data = np.asarray(samples, dtype=float)
    if data.ndim != 2 or data.shape[1] != 7:
        raise NoiseCalError(
            f"samples must be (n, 7): t, ax, ay, az, gx, gy, gz; got shape {data.shape}"
        )
    _check_finite(data)
    rate = _check_time(data[:, 0], rate_hz)
    n = len(data)
    duration = n / rate
    if duration < MIN_SECONDS:
        raise NoiseCalError(
            f"{duration:.1f} s of data: too short to measure even the white noise (at least "
            f"{MIN_SECONDS:.0f} s; 1 to 12 hours for the bias instability and rate random walk)"
        )
    if tau_min * STOP_RATIO * 8 > duration:
        raise NoiseCalError(
            f"tau_min {tau_min:g} s leaves too few taus in {duration:.0f} s of data"
        )
    _check_still(data, rate)
    notes = []
    short = duration < min_bias_seconds
    if short:
        notes.append(
            f"the recording is {duration / 60:.1f} min: bias instability and rate random walk "
            f"need at least {min_bias_seconds / 60:.0f} min (1 to 12 hours to be well determined)"
        )
    stages = [_allan_fit(name, data[:, 1 + i], rate, tau_min) for i, name in enumerate(CHANNELS)]
    boots = _bootstrap(stages, duration)
    fits = tuple(
        _finish(st, b, short, min_bias_seconds, duration)
        for st, b in zip(stages, boots, strict=True)
    )
    return NoiseFit(rate, duration, n, tau_min, fits, tuple(notes))


def load_samples(path) -> np.ndarray:
    """The (n, 7) samples t, ax, ay, az, gx, gy, gz of a recording directory of
    ``insd run`` (its frames through its calibration snapshot, t = counter / rate) or
    of a sample table (the replay format of README, ``daq.record.tables``: CSV, Parquet or
    Arrow; other columns are ignored, empty cells and ``nan`` read as NaN, which
    ``analyse`` refuses by line). ``TableError`` names the file, line and column."""
    path = Path(path)
    if path.is_dir():
        return load_recording(path)
    return read_samples(path).samples


def load_recording(path) -> np.ndarray:
    """The (n, 7) samples of a recording directory (``daq.record.recorder``): every frame,
    t = counter / the recorded rate (s), counts through the recording's calibration
    snapshot to m/s^2 and rad/s."""
    from daq.record.recorder import Recording
    from hal.calibration import Calibration
    from hal.config import CalibrationConfig

    path = Path(path)
    try:
        rec = Recording(path)
    except FileNotFoundError as e:
        raise TableError(str(e)) from None
    source = rec.config["daemon"]["source"]
    rate = float(rec.meta.get("rate_hz") or source.get("rate_hz", DEFAULT_RATE_HZ))
    cal = Calibration(CalibrationConfig.model_validate(rec.config["calibration"]))
    blocks = [(b.counter, b.counts) for b in rec.frames()]
    if not blocks:
        raise TableError(f"{path}: the recording has no frames")
    counter = np.concatenate([c for c, _ in blocks]).astype(float)
    counts = np.concatenate([k for _, k in blocks])
    return np.column_stack([counter / rate, cal.apply(counts)])


# --- the Allan deviation and the fit ------------------------------------------------


def _require(*modules: str) -> None:
    """The optional libraries of the noise calibration, or a message saying how to
    install them (they are the ``noise`` extra, not needed on the trailer)."""
    import importlib.util

    absent = [m for m in modules if importlib.util.find_spec(m) is None]
    if absent:
        raise NoiseCalError(
            f"the noise calibration needs {', '.join(absent)}: pip install 'insd[noise]'"
        )


_SERIES = 0.05  # below this x the closed forms cancel; their series to x^4 are exact to 1e-7


def _gm(x):
    """Allan variance of a unit-variance first-order Gauss-Markov process at tau = x T
    (IEEE 952-1997 annex C, exponentially correlated noise):
    g(x) = (2x - 3 + 4 e^-x - e^-2x) / x^2 = 2x/3 - x^2/2 + 7x^3/30 - x^4/12 + ..."""
    x = np.asarray(x, dtype=float)
    small = x < _SERIES
    xs = np.where(small, 1.0, x)
    closed = (2 * xs - 3 + 4 * np.exp(-xs) - np.exp(-2 * xs)) / (xs * xs)
    return np.where(small, x * (2 / 3 - x * (1 / 2 - x * (7 / 30 - x / 12))), closed)


def _gm_dlog(x):
    """x g'(x) = (2 - 4 e^-x + 2 e^-2x) / x - 2 g(x) = 2x/3 - x^2 + 7x^3/10 - x^4/3 + ..."""
    x = np.asarray(x, dtype=float)
    small = x < _SERIES
    xs = np.where(small, 1.0, x)
    closed = (2 - 4 * np.exp(-xs) + 2 * np.exp(-2 * xs)) / xs - 2 * _gm(xs)
    return np.where(small, x * (2 / 3 - x * (1 - x * (7 / 10 - x / 3))), closed)


@lru_cache(maxsize=4096)
def _edf(alpha: int, m: int, n_phase: int) -> float:
    from allantools import ci

    return float(ci.edf_greenhall(alpha=alpha, d=2, m=m, N=n_phase, overlapping=True))


def _alphas(log_tau: np.ndarray, log_var: np.ndarray) -> np.ndarray:
    """Power-law noise type (alpha 0 white, -1 flicker, -2 random walk of the rate)
    from the local slope mu of the Allan variance (tau^mu, mu = -alpha - 1)."""
    mu = np.gradient(log_var, log_tau) if len(log_tau) > 1 else np.array([-1.0])
    return np.clip(np.round(-mu - 1.0), -2, 0).astype(int)


@dataclass
class _Stage:
    """One channel between its fit and its uncertainties."""

    name: str
    taus: np.ndarray
    adev: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    edf: np.ndarray
    fitted: np.ndarray
    p: np.ndarray | None = None  # None: the channel does not vary
    jac: np.ndarray | None = None
    chi2: float = math.nan  # reduced
    profile: list = field(default_factory=list)  # (chi-square, params) at fixed T


def _allan_fit(name, y, rate, tau_min) -> _Stage:
    import allantools
    from allantools import ci

    n = len(y)
    # octaves anchored at 1 s (N is sigma there), from one sample to a quarter of the record
    k = np.arange(math.floor(-math.log2(rate)), math.floor(math.log2(n / STOP_RATIO / rate)) + 1)
    m = np.unique(np.maximum(1, np.ceil(rate * 2.0**k - 1e-6)).astype(np.int64))
    taus, adev, _, _ = allantools.oadev(y, rate=rate, data_type="freq", taus=m / rate)
    taus, adev = np.asarray(taus, dtype=float), np.asarray(adev, dtype=float)
    ms = np.round(taus * rate).astype(int)
    fitted = taus >= tau_min * (1 - 1e-9)

    def edf_of(alpha):
        return np.array([_edf(int(a), int(k), n + 1) for a, k in zip(alpha, ms, strict=True)])

    if not np.all(adev[fitted] > 0):
        edf = edf_of(np.zeros(len(taus), dtype=int))
        return _Stage(name, taus, adev, adev, adev, edf, fitted)
    # two passes: the noise type of each point (for its degrees of freedom) first
    # from the measured slope, then from the fitted model's
    edf = edf_of(_alphas(np.log(taus), 2 * np.log(np.maximum(adev, 1e-300))))
    p, jac, chi2 = _fit(taus[fitted], adev[fitted], edf[fitted])
    edf = edf_of(_alphas(np.log(taus), np.log(_model_var(p, taus))))
    p, jac, chi2 = _fit(taus[fitted], adev[fitted], edf[fitted], start=p)
    lo, hi = np.empty_like(adev), np.empty_like(adev)
    for i, (a, e) in enumerate(zip(adev, edf, strict=True)):
        lo[i], hi[i] = ci.confidence_interval(a, e)
    tf = taus[fitted]
    profile = [
        _fit_fixed_t(tf, adev[fitted], edf[fitted], t, p)
        for t in np.geomspace(tf[0], tf[-1], PROFILE_POINTS)
    ]
    profile.append(_fit_fixed_t(tf, adev[fitted], edf[fitted], p[2], p))
    return _Stage(name, taus, adev, lo, hi, edf, fitted, p, jac, chi2, profile)


def _finish(st: _Stage, boot, short, min_bias_seconds, duration) -> ChannelFit:
    sensor = "accel" if st.name in SENSORS["accel"] else "gyro"
    f = st.fitted
    if st.p is None:
        flat = Term(None, reason="the channel does not vary (a constant or a dead sensor)")
        return ChannelFit(
            st.name,
            sensor,
            st.taus,
            st.adev,
            st.lo,
            st.hi,
            st.edf,
            f,
            flat,
            flat,
            flat,
            flat,
            (0.0, 0.0, 1.0, 0.0),
            None,
            None,
            math.nan,
        )
    terms = _judge(st, boot, short, min_bias_seconds, duration)
    tf = st.taus[f]
    sig = np.sqrt(_model_var(st.p, tf))
    k = int(np.argmin(sig))
    floor, floor_tau = (float(sig[k]), float(tf[k])) if 0 < k < len(tf) - 1 else (None, None)
    return ChannelFit(
        st.name,
        sensor,
        st.taus,
        st.adev,
        st.lo,
        st.hi,
        st.edf,
        f,
        *terms,
        params=tuple(float(v) for v in st.p),
        floor=floor,
        floor_tau=floor_tau,
        chi2=st.chi2,
    )


def _model_var(p, tau):
    n, q, t, k = p
    return n * n / tau + q * q * _gm(tau / t) + k * k * tau / 3.0


def _fit(tau, adev, edf, start=None, grid=True):
    """Weighted least squares of log sigma: var(ln sigma_hat) = 1 / (2 edf).
    Parameters ln N, ln q, ln T, ln K (positive, of any scale); a term the data do
    not need sinks to its lower bound. Starts: T over the fitted taus (and the
    previous pass's values), the best kept. Returns (N, q, T, K), the Jacobian of
    the weighted residuals in the log parameters, the reduced chi-square."""
    from scipy.optimize import least_squares

    w = np.sqrt(2.0 * edf)
    ln_s = np.log(adev)
    scale_n = float(np.max(adev * np.sqrt(tau)))
    scale_q = float(np.max(adev))
    scale_k = float(np.max(adev * np.sqrt(3.0 / tau)))
    lower = np.log([scale_n * 1e-6, scale_q * 1e-6, tau[0], scale_k * 1e-6])
    upper = np.log([scale_n * 10, scale_q * 10, tau[-1], scale_k * 10])

    def parts(x):
        n, q, t, k = np.exp(x)
        u = tau / t
        return n * n / tau, q * q * _gm(u), k * k * tau / 3.0, q * q * _gm_dlog(u), w

    def resid(x):
        a, b, c, _, _ = parts(x)
        return w * (0.5 * np.log(a + b + c) - ln_s)

    def jac(x):
        # d(ln sigma) / d(ln N, ln q, ln T, ln K): each term's share of the variance
        # (the correlation time: minus half the hump's log-slope share)
        a, b, c, d, _ = parts(x)
        v = a + b + c
        return (w / v)[:, None] * np.column_stack([a, b, -0.5 * d, c])

    starts = [
        np.log(
            [
                adev[0] * math.sqrt(tau[0]),
                np.min(adev) / GM_PEAK * 0.5,
                t0,
                adev[-1] * math.sqrt(3.0 / tau[-1]) * 0.5,
            ]
        )
        for t0 in (np.geomspace(tau[0], tau[-1], 8) if grid else ())
    ]
    if start is not None:
        starts.append(np.log(start))
    best = None
    for x0 in starts:
        x0 = np.clip(x0, lower + 1e-9, upper - 1e-9)
        r = least_squares(
            resid,
            x0,
            jac=jac,
            bounds=(lower, upper),
            method="trf",
            x_scale=1.0,
            ftol=1e-6,
            xtol=1e-6,
            gtol=1e-6,
        )
        if best is None or r.cost < best.cost:
            best = r
    dof = max(1, len(tau) - 4)
    return np.exp(best.x), best.jac, float(2.0 * best.cost / dof)


def _chi2(p, tau, adev, edf) -> float:
    """The fit's chi-square: sum of 2 edf (ln sigma_model - ln sigma_hat)^2."""
    return float(np.sum(2.0 * edf * (0.5 * np.log(_model_var(p, tau)) - np.log(adev)) ** 2))


def _fit_fixed_t(tau, adev, edf, t, start) -> tuple[float, np.ndarray]:
    """The fit with the correlation time held at ``t``: (chi-square, (N, q, T, K)).
    The chi-square over a grid of T is the profile that shows how far the bias
    instability and the rate random walk can trade against each other."""
    from scipy.optimize import least_squares

    w = np.sqrt(2.0 * edf)
    ln_s = np.log(adev)
    scale = np.array([np.max(adev * np.sqrt(tau)), np.max(adev), np.max(adev * np.sqrt(3 / tau))])
    lower, upper = np.log(scale * 1e-6), np.log(scale * 10)
    g = _gm(tau / t)

    def resid(x):
        n, q, k = np.exp(x)
        return w * (0.5 * np.log(n * n / tau + q * q * g + k * k * tau / 3.0) - ln_s)

    def jac(x):
        n, q, k = np.exp(x)
        a, b, c = n * n / tau, q * q * g, k * k * tau / 3.0
        return (w / (a + b + c))[:, None] * np.column_stack([a, b, c])

    x0 = np.clip(
        np.log(np.maximum(np.asarray(start)[[0, 1, 3]], 1e-300)), lower + 1e-9, upper - 1e-9
    )
    r = least_squares(
        resid, x0, jac=jac, bounds=(lower, upper), method="trf", ftol=1e-6, xtol=1e-6, gtol=1e-6
    )
    n, q, k = np.exp(r.x)
    return 2.0 * float(r.cost), np.array([n, q, t, k])


PROFILE_POINTS = 24  # correlation times of the profile, log-spaced over the fitted taus
BOOT_REPLICAS = 32  # simulated recordings per channel for the uncertainties
BOOT_SAMPLES_PER_TAU = 8  # their sample rate: this many samples in the shortest fitted tau


def _bootstrap(stages: list[_Stage], duration: float) -> list[np.ndarray | None]:
    """Per channel, (N, q, T, K, d) of BOOT_REPLICAS recordings simulated from its
    fitted model (the same duration, sampled just fast enough for the fitted taus)
    and fitted the same way: their scatter is the fit's uncertainty. The Allan
    deviations at neighbouring taus of one recording are correlated (strongly so for
    a random walk), which a least-squares covariance ignores; the replicas do not.
    d is the chi-square a fit held at the model's own T loses against the free fit:
    its 68th percentile calibrates the profile over T (see ``_judge``). One set of
    normal draws per replica serves all channels (each channel's scatter is all
    that is used)."""
    import allantools

    from hal.sim.signal import ar1

    live = [st for st in stages if st.p is not None]
    if not live:
        return [None] * len(stages)
    tau = live[0].taus[live[0].fitted]
    rate = BOOT_SAMPLES_PER_TAU / tau[0]
    n = int(duration * rate)
    dt = 1.0 / rate
    m = np.unique(np.maximum(1, np.round(tau * rate)).astype(np.int64))
    tau = m / rate  # the replicas' own taus, within a few % of the recording's
    edf = {}
    for st in live:
        alpha = _alphas(np.log(tau), np.log(_model_var(st.p, tau)))
        edf[st.name] = np.array(
            [_edf(int(a), int(j), n + 1) for a, j in zip(alpha, m, strict=True)]
        )
    out = {st.name: np.empty((BOOT_REPLICAS, 5)) for st in live}
    # drawn from a seed of this recording's Allan deviations: the same recording gives
    # the same figures, two recordings independent ones
    key = hashlib.sha256(b"".join(st.adev.tobytes() for st in live)).digest()
    rng = np.random.default_rng(np.random.SeedSequence(int.from_bytes(key[:8], "little")))
    for r in range(BOOT_REPLICAS):
        w = rng.standard_normal((n, 3))
        w0 = rng.standard_normal()
        walk = np.cumsum(w[:, 2]) * math.sqrt(dt)
        for st in live:
            nn, q, t, k = st.p
            phi = math.exp(-dt / t)
            g = w[:, 1:2] * (q * math.sqrt(1.0 - phi * phi))
            g[0, 0] = w0 * q  # stationary from the start
            y = w[:, 0] * (nn / math.sqrt(dt)) + ar1(g, phi)[:, 0] + k * walk
            _, ad, _, _ = allantools.oadev(y, rate=rate, data_type="freq", taus=tau)
            ad = np.asarray(ad)
            pr, _, _ = _fit(tau, ad, edf[st.name], start=st.p, grid=False)
            # the profile statistic at the true correlation time: how much worse a
            # fit held at the truth's T is than the free one, for the data's profile
            held, _ = _fit_fixed_t(tau, ad, edf[st.name], st.p[2], st.p)
            out[st.name][r, :4] = pr
            out[st.name][r, 4] = max(0.0, held - _chi2(pr, tau, ad, edf[st.name]))
    return [out.get(st.name) for st in stages]


def _judge(st: _Stage, boot, short, min_bias_seconds, duration):
    """Each term with its uncertainty, or not determined with the reason.

    The uncertainty of each log parameter is the largest of: the replicas' scatter
    (half their 16-84 % range); the least-squares one scaled by a misfit; and the
    half-range the parameter takes along the profile over the correlation time,
    over the T whose chi-square is within the replicas' 68th percentile of the best
    (or a quarter of the range within their 95th).
    The last is what catches a bias instability and a rate random walk that trade
    against each other: replicas drawn from one of the two explanations do not
    visit the other, the profile does."""
    f = st.fitted
    p, jac, chi2 = st.p, st.jac, st.chi2
    tau, adev, edf = st.taus[f], st.adev[f], st.edf[f]
    n_, q, t, k = p
    var = _model_var(p, tau)
    share = {
        "noise_density": n_ * n_ / tau / var,
        "bias_instability": q * q * _gm(tau / t) / var,
        "rate_random_walk": k * k * tau / 3.0 / var,
    }
    strong = edf >= MIN_EDF
    # covariance of the log parameters over the terms that show at all (a term at
    # its lower bound has a null column), scaled up by a misfit (chi2 > 1)
    idx = {"noise_density": [0], "bias_instability": [1, 2], "rate_random_walk": [3]}
    active = [j for name, js in idx.items() if share[name].max() > 1e-3 for j in js]
    sd = np.full(4, np.inf)
    if active:
        ja = jac[:, active]
        try:
            cov = np.linalg.inv(ja.T @ ja) * max(1.0, chi2)
            sd[active] = np.sqrt(np.maximum(np.diag(cov), 0.0))
        except np.linalg.LinAlgError:
            pass
    lo, hi_ = np.percentile(np.log(boot[:, :4]), [15.87, 84.13], axis=0)
    sd = np.maximum(sd, (hi_ - lo) / 2.0)
    best = min(c for c, _ in st.profile)
    for pct, z in ((68.27, 1.0), (95.45, 2.0)):
        # 1 sigma from the 68 % set, and from the 95 % set halved: the trade between
        # the bias instability and the rate random walk grows faster than linearly
        level = best + float(np.percentile(boot[:, 4], pct))
        near = np.log([pp for c, pp in st.profile if c <= level] + [p])
        sd = np.maximum(sd, (near.max(axis=0) - near.min(axis=0)) / (2.0 * z))
    span = f"tau = {tau[0]:.4g} s and {tau[-1]:.4g} s"  # the fitted taus
    # what no term can exceed: its own Allan deviation stays under the measured one's
    # 99 % upper bound at every tau (for the Gauss-Markov term, whatever its
    # correlation time within the fitted taus)
    from allantools import ci

    hi = np.array(
        [ci.confidence_interval(a, e, ci=BOUND_CI)[1] for a, e in zip(adev, edf, strict=True)]
    )
    grid = np.geomspace(tau[0], tau[-1], 60)
    gm_bound = max(float(np.min(hi / np.sqrt(_gm(tau / tc)))) for tc in grid)
    bounds = {
        "noise_density": float(np.min(hi * np.sqrt(tau))),
        "bias_instability": gm_bound,
        "rate_random_walk": float(np.min(hi * np.sqrt(3.0 / tau))),
    }
    slope = {
        "noise_density": "white noise (the -1/2 slope)",
        "bias_instability": "bias instability (the Gauss-Markov hump)",
        "rate_random_walk": "rate random walk (the +1/2 slope)",
    }
    values = {"noise_density": n_, "bias_instability": q, "rate_random_walk": k}
    rel = {"noise_density": sd[0], "bias_instability": sd[1], "rate_random_walk": sd[3]}
    out = {}
    for name in ("noise_density", "bias_instability", "rate_random_walk"):
        s = np.where(strong, share[name], 0.0)
        at = float(tau[int(np.argmax(s))])
        reason = ""
        if name != "noise_density" and short:
            reason = (
                f"the recording is {duration / 60:.1f} min, under the "
                f"{min_bias_seconds / 60:.0f} min this term needs"
            )
        elif s.max() < DOMINANT:
            reason = (
                f"no {slope[name]} in the data: it never carries half the Allan "
                f"variance between {span}"
            )
        elif not rel[name] <= MAX_REL_SIGMA:
            reason = (
                f"{slope[name]} too weak to measure: ±{_pct(rel[name])} (1 sigma) "
                f"from the Allan deviation between {span}"
            )
        elif name == "bias_instability" and (t <= tau[0] * 1.01 or t >= tau[-1] / 1.01):
            reason = f"its correlation time runs to the edge of the fitted taus ({span})"
        if reason:
            out[name] = Term(None, reason=reason, upper=bounds[name], tau=at)
        else:
            out[name] = Term(float(values[name]), float(rel[name]), tau=at)
    # the correlation time, with the bias instability only, is allowed a looser bound:
    # the hump's height is read well before its position is
    b = out["bias_instability"]
    if not b.determined:
        tau_term = Term(None, reason="the bias instability is not determined: " + b.reason)
    elif not sd[2] <= MAX_REL_SIGMA_TAU:
        tau_term = Term(
            None,
            reason=(
                f"not pinned down (±{_pct(sd[2])}, 1 sigma): the hump is not separated from the "
                f"slopes beside it between {span}"
            ),
            tau=GM_PEAK_X * float(t),
        )
    else:
        tau_term = Term(float(t), float(sd[2]), tau=GM_PEAK_X * float(t))
    return (out["noise_density"], out["bias_instability"], tau_term, out["rate_random_walk"])


def _pct(x: float) -> str:
    """A relative uncertainty as a percentage, two figures."""
    if not math.isfinite(x):
        return "unbounded"
    return f"{100 * x:.2g} %" if x < 1 else f"{100 * x:.0f} %"


# --- checks on the recording --------------------------------------------------------


def _check_finite(data: np.ndarray) -> None:
    bad = ~np.isfinite(data).all(axis=1)
    if bad.any():
        i = int(np.argmax(bad))
        cols = [SAMPLE_COLUMNS[j] for j in np.flatnonzero(~np.isfinite(data[i]))]
        where = f"sample {i}"
        if math.isfinite(data[i, 0]):
            where += f" (t = {data[i, 0]:.6g} s)"
        raise NoiseCalError(
            f"{int(bad.sum())} of {len(data)} samples are NaN or infinite, the first at {where} "
            f"in {', '.join(cols)}; the Allan deviation needs an unbroken series: analyse a "
            "stretch without them"
        )


def _check_time(t: np.ndarray, rate_hz: float | None) -> float:
    if len(t) < 3:
        raise NoiseCalError(f"{len(t)} samples: nothing to analyse")
    dt = np.diff(t)
    back = dt <= 0
    if back.any():
        i = int(np.argmax(back)) + 1
        raise NoiseCalError(
            f"the time column goes back or stands still {int(back.sum())} times, first at "
            f"sample {i} (t = {t[i - 1]:.6g} s then {t[i]:.6g} s)"
        )
    # the mean rate over the record (a median step carries the clock's float noise);
    # nine figures drop the rounding of the time column, not a real odd rate
    rate_t = float(f"{(len(t) - 1) / (t[-1] - t[0]):.9g}")
    if rate_hz is not None:
        if not rate_hz > 0:
            raise NoiseCalError(f"rate_hz must be > 0, got {rate_hz}")
        if abs(rate_t / rate_hz - 1.0) > 0.01:
            raise NoiseCalError(
                f"the time column says {rate_t:.6g} Hz, rate_hz says {rate_hz:.6g} Hz"
            )
    rate = float(rate_hz) if rate_hz is not None else rate_t
    gaps = dt > 1.5 / rate
    if gaps.any():
        i = int(np.argmax(gaps))
        raise NoiseCalError(
            f"{int(gaps.sum())} gaps in the time column, the first after t = {t[i]:.6g} s "
            f"({dt[i]:.4g} s without samples at {rate:.6g} Hz); the Allan deviation needs an "
            "unbroken series: analyse a stretch without gaps"
        )
    return rate


def _check_still(data: np.ndarray, rate: float) -> None:
    """Refuse a box that moved: the mean of a 1 s window jumping from its neighbour's
    by more than MOVE_SIGMAS robust sigmas of such jumps (the white noise and the
    bias wander move it by about one), or a window scattered STD_RATIO times more
    than the usual window (handling, vibration) on any channel."""
    w = max(2, int(round(WINDOW_S * rate)))
    nwin = len(data) // w
    if nwin < 10:
        return
    y = data[: nwin * w, 1:].reshape(nwin, w, 6)
    means, stds = y.mean(axis=1), y.std(axis=1)
    d = np.diff(means, axis=0)
    mad = 1.4826 * np.median(np.abs(d - np.median(d, axis=0)), axis=0)
    floor = 1e-12 * (np.abs(means).max(axis=0) + 1e-300)
    scale = np.maximum(mad, floor)
    z = np.abs(d) / scale
    jump = np.zeros((nwin, 6), dtype=bool)
    jump[1:] |= z > MOVE_SIGMAS
    med = np.median(stds, axis=0)
    shaky = stds > STD_RATIO * np.maximum(med, floor)
    moved = jump | shaky
    bad = moved.any(axis=1)
    if not bad.any():
        return
    k = int(np.argmax(bad))
    ch = int(np.argmax(moved[k]))
    t0 = data[0, 0]
    what = []
    if jump[k, ch]:
        what.append(f"stepping by {z[k - 1, ch]:.0f} noise sigmas")
    if shaky[k, ch]:
        what.append(f"scattering {stds[k, ch] / med[ch]:.0f} times the usual")
    what = f"{CHANNELS[ch]} " + " and ".join(what)
    # the longest stretch between moved windows, for the message
    flags = np.concatenate([[True], bad, [True]])
    starts = np.flatnonzero(flags[:-1] & ~flags[1:])  # first still window of a run
    ends = np.flatnonzero(~flags[:-1] & flags[1:])  # one past its last
    j = int(np.argmax(ends - starts)) if len(starts) else 0
    still = (
        f"the longest still stretch is t = {t0 + starts[j] * w / rate:.6g} to "
        f"{t0 + ends[j] * w / rate:.6g} s ({(ends[j] - starts[j]) * w / rate / 60:.1f} min)"
        if len(starts)
        else "no stretch is still"
    )
    raise NoiseCalError(
        f"the box moved: {int(bad.sum())} of {nwin} windows of {WINDOW_S:g} s change more than "
        f"the noise allows, the first at t = {t0 + k * w / rate:.6g} s ({what}); {still}: "
        "record a box standing still, or analyse that stretch alone"
    )


# --- the IMU TOML -------------------------------------------------------------------

_LABEL = {
    "accel": {
        "noise_density": "VRW",
        "bias_instability": "B",
        "bias_tau": "tau",
        "rate_random_walk": "K",
    },
    "gyro": {
        "noise_density": "ARW",
        "bias_instability": "B",
        "bias_tau": "tau",
        "rate_random_walk": "RRW",
    },
}


def _datasheet(sensor: str, term: str, value: float) -> tuple[float, str]:
    """A value (SI) in the unit a datasheet gives it in."""
    if term == "bias_tau":
        return value, "s"
    if sensor == "accel":
        return {
            "noise_density": (value / UG, "ug/sqrt(Hz)"),
            "bias_instability": (value / UG, "ug"),
            "rate_random_walk": (value / UG, "ug/sqrt(s)"),
        }[term]
    return {
        "noise_density": (value / DEG * 60.0, "deg/sqrt(h)"),
        "bias_instability": (value / DEG_H, "deg/h"),
        "rate_random_walk": (value / DEG_H * 60.0, "deg/h/sqrt(h)"),
    }[term]


def _sig(v: float) -> str:
    """Three significant figures, without an exponent from 0.001 to 99999."""
    if v == 0 or not 1e-3 <= abs(v) < 1e5:
        return f"{v:.3g}"
    digits = max(0, 2 - math.floor(math.log10(abs(v))))
    return f"{v:.{digits}f}"


def _num(v: float) -> str:
    return repr(float(f"{v:.6g}"))


def _value(v) -> str:
    """A base value as given (all its digits): a number or a list of 3."""
    if isinstance(v, (list, tuple, np.ndarray)):
        vals = [float(x) for x in np.ravel(v)]
        if len(vals) == 3 and len(set(vals)) > 1:
            return "[" + ", ".join(repr(x) for x in vals) + "]"
        v = vals[0]
    return repr(float(v))


def _undetermined(sensor, term, terms) -> list[str]:
    """'x y z: reason (at most ...)' per distinct reason of the axes not determined,
    the bounds in the datasheet's unit."""
    reasons: dict[str, list[tuple[str, Term]]] = {}
    for a, t in zip("xyz", terms, strict=True):
        if not t.determined:
            reasons.setdefault(t.reason, []).append((a, t))
    out = []
    for reason, axes in reasons.items():
        line = f"{' '.join(a for a, _ in axes)}: {reason}"
        bounds = [
            f"{a} {_sig(_datasheet(sensor, term, t.upper)[0])}"
            for a, t in axes
            if t.upper is not None
        ]
        if bounds:
            unit = _datasheet(sensor, term, 1.0)[1]
            line += f"; at most {', '.join(bounds)} {unit} ({100 * BOUND_CI:.0f} % bound)"
        out.append(line)
    return out


def _toml_term(sensor, term, fits, base, origin) -> list[str]:
    terms = [f.term(term) for f in fits]
    axes = "xyz"
    unit = _datasheet(sensor, term, 1.0)[1]
    base_v = base.get(term)
    base3 = None if base_v is None else np.broadcast_to(np.asarray(base_v, dtype=float), (3,))
    missing = [f"#   not determined on {r}" for r in _undetermined(sensor, term, terms)]
    if missing and base3 is None:
        measured = ", ".join(
            f"{a} {_num(t.value)} ±{_pct(t.rel_sigma)}"
            for a, t in zip(axes, terms, strict=True)
            if t.determined
        )
        head = f"# {term} left out" + (f" (measured {measured})" if measured else "") + ":"
        return [head, *missing]
    vals = [t.value if t.determined else float(base3[i]) for i, t in enumerate(terms)]
    shown = [_sig(_datasheet(sensor, term, v)[0]) for v in vals]
    if not any(t.determined for t in terms):
        comment = f"{unit}: {', '.join(shown)}, from the base {origin}"
    else:
        comment = f"{unit}: " + ", ".join(
            f"{v} ±{_pct(t.rel_sigma)}" if t.determined else f"{v} from the base"
            for v, t in zip(shown, terms, strict=True)
        )
    if term == "bias_instability":
        floors = [(axes[i], f) for i, f in enumerate(fits) if f.floor is not None]
        if floors:
            fl = ", ".join(f"{a} {_sig(_datasheet(sensor, term, f.floor)[0])}" for a, f in floors)
            comment += f"; Allan floor {fl} (a datasheet's B = floor / {FLOOR_FACTOR:.3f})"
    return [f"{term} = [{', '.join(_num(v) for v in vals)}]  # {comment}", *missing]


def _base_origin(base) -> str:
    if base is None:
        return ""
    if isinstance(base, Mapping):
        return "table"
    return f'"{base}"'


def _base_tables(base) -> dict:
    """{"accel": {...}, "gyro": {...}} of a base IMU: a preset name, a TOML path or
    its parsed table ({"imu": {...}} or the [imu] table itself)."""
    if base is None:
        return {}
    if isinstance(base, Mapping):
        imu = base.get("imu", base)
        return {s: dict(imu.get(s, {})) for s in ("accel", "gyro") if s in imu}
    text = str(base)
    p = Path(text)
    if p.suffix == ".toml" or p.is_file():
        try:
            return _base_tables(read_toml(p, "base IMU file"))
        except TomlFileError as exc:
            raise NoiseCalError(str(exc)) from None
    from hal.imufile import resolve_imu
    from hal.sim.sensors import ACCEL_PRESETS, GYRO_PRESETS

    try:  # an IMU preset or an "accel+gyro" pair (ja5v+fog), as --imu takes them
        spec = resolve_imu(text)
        return {s: getattr(spec, s).model_dump(exclude_none=True) for s in ("accel", "gyro")}
    except ValueError:
        pass
    out = {}  # one triad's preset (fog: a gyro; ja5v: an accelerometer)
    if text in ACCEL_PRESETS:
        out["accel"] = _preset_table(ACCEL_PRESETS[text]())
    if text in GYRO_PRESETS:
        out["gyro"] = _preset_table(GYRO_PRESETS[text]())
    if not out:
        known = sorted(set(ACCEL_PRESETS) | set(GYRO_PRESETS))
        raise NoiseCalError(
            f"unknown base {text!r}: neither a TOML file, a preset {known} "
            "nor a pair ACCEL+GYRO of them (ja5v+fog)"
        )
    return out


def check_base(base) -> None:
    """NoiseCalError if ``base`` (see ``NoiseFit.to_toml``) cannot be read: said before a
    long recording is analysed, not after."""
    _base_tables(base)


def _preset_table(m) -> dict:
    """A simulator preset in the IMU description's terms (``SensorModel.spec``: the
    class the preset instrument stands for), as a TOML table."""
    return m.spec().model_dump(exclude_none=True)


def _describe(fit: NoiseFit) -> str:
    """Two lines: the recording and the method."""
    return (
        f"{fit.duration_s / 3600:.2f} h at {fit.rate_hz:.6g} Hz ({fit.n_samples} samples): "
        f"overlapping Allan deviation (allantools) at octave taus,\n"
        f"white noise + Gauss-Markov + rate random walk fitted from {fit.tau_min:g} s to "
        f"{fit.channels[0].taus[-1]:.4g} s"
    )


# --- the plot -----------------------------------------------------------------------

_COLOURS = ("tab:blue", "tab:orange", "tab:green")
_STYLES = {"white": (0, (6, 3)), "gm": (0, (6, 2, 1.5, 2)), "rrw": (0, (1.5, 2))}


def plot(fit: NoiseFit, path) -> Path:
    """Log-log Allan deviation of both triads as a PNG at ``path``: accelerometers
    (m/s^2) and gyros (deg/h), each axis in its colour with its 1-sigma error bars
    (hollow: below tau_min, not fitted), the fitted model (solid) and its determined
    terms (dashed: white noise, bias instability, rate random walk)."""
    _require("matplotlib")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(14, 7.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(1, 2)
    scale = {"accel": 1.0, "gyro": 1.0 / DEG_H}
    ylabel = {"accel": "Allan deviation σ(τ), m/s²", "gyro": "Allan deviation σ(τ), °/h"}
    title = {"accel": "Accelerometers", "gyro": "Gyros"}
    for ax, sensor in zip(axes, ("accel", "gyro"), strict=True):
        s = scale[sensor]
        handles = []
        for colour, c in zip(_COLOURS, fit.sensor(sensor), strict=True):
            f = c.fitted
            for mask, face in ((f, colour), (~f, "white")):
                if mask.any():
                    ax.errorbar(
                        c.taus[mask],
                        c.adev[mask] * s,
                        yerr=[(c.adev - c.adev_lo)[mask] * s, (c.adev_hi - c.adev)[mask] * s],
                        fmt="o",
                        ms=4.5,
                        color=colour,
                        mfc=face,
                        ecolor=colour,
                        elinewidth=1,
                        capsize=2,
                        zorder=3,
                    )
            tau = np.geomspace(c.taus[f][0], c.taus[-1], 200)
            ax.plot(tau, c.model(tau) * s, color=colour, lw=1.8, zorder=2)
            tau = np.geomspace(c.taus[0], c.taus[-1], 200)
            for part, term in (
                ("white", "noise_density"),
                ("gm", "bias_instability"),
                ("rrw", "rate_random_walk"),
            ):
                if c.term(term).determined:
                    ax.plot(
                        tau,
                        c.model(tau, part) * s,
                        color=colour,
                        lw=1.1,
                        ls=_STYLES[part],
                        alpha=0.9,
                        zorder=1,
                    )
            handles.append(Line2D([], [], color=colour, marker="o", lw=1.8, label=_axis_label(c)))
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("averaging time τ, s")
        ax.set_ylabel(ylabel[sensor])
        ax.set_title(title[sensor])
        ax.grid(True, which="major", alpha=0.4)
        ax.grid(True, which="minor", alpha=0.12)
        lo = min(np.min(c.adev_lo[c.adev_lo > 0]) for c in fit.sensor(sensor)) * s
        hi = max(np.max(c.adev_hi) for c in fit.sensor(sensor)) * s
        ax.set_ylim(lo / 2.5, hi * 2.5)
        # legends below the panels: the curves fill every corner of a long record
        ax.legend(
            handles=handles,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.13),
            fontsize=9,
            title="axis: fitted terms (n/d: not determined)",
            title_fontsize=9,
            frameon=False,
        )
    k = "dimgray"
    styles = [
        Line2D([], [], color=k, marker="o", ls="none", label="measured, 1σ bars"),
        Line2D(
            [],
            [],
            color=k,
            marker="o",
            mfc="white",
            ls="none",
            label=f"measured below τ = {fit.tau_min:g} s, not fitted",
        ),
        Line2D([], [], color=k, lw=1.8, label="fitted model"),
        Line2D([], [], color=k, lw=1.1, ls=_STYLES["white"], label="white noise N/√τ (slope −½)"),
        Line2D(
            [], [], color=k, lw=1.1, ls=_STYLES["gm"], label="bias instability (Gauss-Markov hump)"
        ),
        Line2D(
            [], [], color=k, lw=1.1, ls=_STYLES["rrw"], label="rate random walk K√(τ/3) (slope +½)"
        ),
    ]
    fig.legend(handles=styles, loc="outside lower center", ncols=3, fontsize=9, frameon=False)
    fig.suptitle(
        f"Allan deviation of a {fit.duration_s / 3600:.2f} h standstill at {fit.rate_hz:.6g} Hz",
        fontsize=12,
    )
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


_PRETTY = {"ug": "µg", "sqrt(Hz)": "√Hz", "sqrt(s)": "√s", "sqrt(h)": "√h", "deg": "°"}


def _axis_label(c: ChannelFit) -> str:
    parts = []
    for name in ("noise_density", "bias_instability", "rate_random_walk"):
        t = c.term(name)
        label = _LABEL[c.sensor][name]
        if t.determined:
            v, unit = _datasheet(c.sensor, name, t.value)
            for a, b in _PRETTY.items():
                unit = unit.replace(a, b)
            parts.append(f"{label} {_sig(v)} {unit}")
        else:
            parts.append(f"{label} n/d")
    return f"{c.channel}: " + ", ".join(parts)
