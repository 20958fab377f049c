"""One simulated survey, navigated and scored: what ``insd simulate`` and the studies
(``daq.study``) share, so both evaluate a run the same way."""

from __future__ import annotations

import math

import numpy as np

from daq.post.postprocess import SummarySink
from daq.record.tables import SAMPLE_COLUMNS
from hal.sim import Scenario, simulate_scenario
from hal.sim.sensors import imu_spec
from ins import metrics
from ins.attitude import euler_from_quat
from ins.config import NavConfig
from ins.knownpoints import KnownPoint
from ins.marks import Mark
from ins.survey import BATCH, run_survey

#: s into the last stay where ``known_ends`` stands the survey on its known point
END_SETTLE = 1.0


def sensors(nav: NavConfig, scenario: Scenario) -> tuple[dict, object]:
    """What the simulator draws and what the navigator is told: (overrides of the
    scenario's sensors, the IMU description). Without ``imu`` among the navigation's
    given fields, the scenario's presets (``accel``, ``gyro``) and their description;
    with it, sensors drawn from that description (``--imu mems`` simulates MEMS), unless
    the scenario names its sensors too: then those are simulated and the navigator is
    told ``imu`` (a mismatch made on purpose)."""
    from hal.sim.sensors import ACCEL_PRESETS, GYRO_PRESETS, SensorModel
    from ins.imupresets import preset_spec

    if "imu" not in nav.model_fields_set:
        return {}, imu_spec(scenario.accel, scenario.gyro)
    spec = nav.imu
    if {"accel", "gyro"} & scenario.model_fields_set:
        return {}, spec
    a, _, g = spec.name.partition("+")
    if a in ACCEL_PRESETS and g in GYRO_PRESETS and spec == preset_spec(a, g):
        return {"accel": a, "gyro": g}, spec  # the presets by name: the same run as theirs
    return {
        "accel": SensorModel.from_spec(spec.accel, scenario.seed, 0, name=spec.name),
        "gyro": SensorModel.from_spec(spec.gyro, scenario.seed, 1, name=spec.name),
    }, spec


def simulate_survey(
    nav: NavConfig,
    scenario: Scenario | None = None,
    *,
    mark_error: float = 0.0,
    auto_marks: bool = False,
    **overrides,
):
    """Simulate ``scenario`` (``overrides``: richer values, e.g. SensorModels) and navigate
    it with ``nav``: (sim, the marks used, the survey's result).

    Every mark is shifted by ``mark_error`` s (+ late, - early) and kept inside the
    data; ``auto_marks`` ignores the button and finds the stops in the data. The
    navigator is told the simulated sensors' description (``hal.sim.sensors.imu_spec``):
    their class, not the drawn instrument's values.
    """
    scenario = scenario or Scenario()
    if overrides:  # the caller's own sensors (a study's drawn instruments)
        imu = imu_spec(overrides.get("accel", scenario.accel), overrides.get("gyro", scenario.gyro))
    else:
        overrides, imu = sensors(nav, scenario)
    sim = simulate_scenario(scenario, earth=nav.earth(), **overrides)
    nav = nav.replace(imu=imu)
    if auto_marks:
        marks = "auto"
    else:
        t_end = sim.samples[-1, 0]
        marks = [(k, min(max(t + mark_error, 0.0), t_end)) for k, t in sim.marks]
    result = run_survey(sim.samples, marks, nav, sim.earth, rate_hz=sim.rate)
    # the marks the survey was given (what a CSV carries as pressed; the smoother's
    # refined ones are in result.marks), or with auto marks the detected ones
    return sim, (result.marks if auto_marks else marks), result


class SimSummarySink(SummarySink):
    """The figures of ``insd simulate`` from the final samples as they come (a sink of
    ``daq.post.postprocess.navigate_chunks``): the end point at the true last stop, the
    errors against the truth, along the route the real-time ones too."""

    def __init__(self, true_marks, route_length: float) -> None:
        super().__init__()
        self.marks(true_marks)
        self.route_length = float(route_length)
        self._max_rt: list[float] = []
        self._walked = 0.0  # the truth's horizontal length so far, m
        self._prev = None  # the truth's latest position

    def rows(self, done, truth) -> None:
        super().rows(done, truth)
        if not len(done):
            return
        self._max_rt.append(metrics.max_h(done.states.pos, truth))
        # metrics.horizontal_distance, carried over the pieces (a running sum, the same
        # additions in the same order)
        p = truth if self._prev is None else np.concatenate([self._prev, truth])
        step = np.hypot(np.diff(p[:, 0]), np.diff(p[:, 1]))
        self._walked = float(np.cumsum(np.concatenate([[self._walked], step]))[-1])
        self._prev = truth[-1:].copy()

    def result(self, nav, problems, segments) -> dict:
        base = super().result(nav, problems, segments)
        return {
            "eps_h": base["eps_h"],
            "eps_v": base["eps_v"],
            "max_h": base["max_h"],
            "max_h_realtime": float(np.max(self._max_rt)) if self._max_rt else 0.0,
            "distance_m": self.route_length,
            "horizontal_m": self._walked,
            "duration_s": base["duration_s"],
            "samples": base["samples"],
            "segments": base["segments"],
            "end_estimate": base["end_estimate"],
            "end_true": [float(v) for v in self.end[2]],
            "sigma_h": base["sigma_h"],
            "sigma_v": base["sigma_v"],
            # the end point's normalised errors squared, expectation 1 each (sigma_h^2 is
            # the sum of the two horizontal variances)
            "nees_h": base["eps_h"] ** 2 / base["sigma_h"] ** 2 if base["sigma_h"] else None,
            "nees_v": base["eps_v"] ** 2 / base["sigma_v"] ** 2 if base["sigma_v"] else None,
            "consistency": base["consistency"],
            "rejected": base["rejected"],
            "gaps": base["gaps"],
            "problems": base["problems"],
        }


def summary(sim, marks, result) -> dict:
    """The figures of a whole simulated survey (``simulate_survey``'s): the sink's, fed
    it at once."""
    from ins.stitch import Stitched

    st = result.states
    sink = SimSummarySink(sim.marks, sim.route.length)
    sink.rows(Stitched(0, st, result.corrected, result.sigma_h, result.sigma_v, {}), sim.truth.r)
    return sink.result(result.navigator, result.problems, len({s.index for s in result.segments}))


def gnss_origin(nav: NavConfig) -> tuple[float, float, float]:
    """The simulated survey's start on the Earth: the navigation's origin, or where it has
    no longitude the fake board's placeholder (``daq.config.FAKE_ORIGIN``) at its
    latitude."""
    from daq.config import FAKE_ORIGIN

    o = nav.origin
    if o.geodetic:
        return (o.latitude, o.longitude, o.height)
    return (o.latitude, FAKE_ORIGIN["longitude"], FAKE_ORIGIN["height"])


def simulate_gnss(
    nav: NavConfig,
    sim,
    quality: str,
    rate_hz: float = 1.0,
    utc0: float | None = None,
    lever_arm=(0.0, 0.0, 0.0),
    outages=(),
    seed: int | None = None,
):
    """The simulated receiver's epochs over ``sim`` (``hal.sim.SimChunks``)
    (``hal.sim.gnss.simulate_fixes``), at the navigation's origin and declination."""
    from hal.sim.gnss import DEFAULT_UTC0, simulate_fixes

    return simulate_fixes(
        sim.route,
        sim.profile,
        sim.earth,
        gnss_origin(nav),
        nav.origin.declination,
        quality,
        rate_hz,
        sim.seed if seed is None else seed,
        DEFAULT_UTC0 if utc0 is None else utc0,
        lever_arm,
        duration=sim.duration,
        outages=outages,
    )


def stream_survey(
    nav: NavConfig,
    scenario: Scenario | None = None,
    *,
    mark_error: float = 0.0,
    auto_marks: bool = False,
    out=None,
    gnss=None,
    sinks=(),
    probes=(),
    marks=None,
    known_ends: bool = False,
    stops: bool = False,
):
    """``simulate_survey`` and ``summary`` in bounded memory, for a survey of any length:
    the simulator makes it chunk by chunk (``hal.sim.simulate_scenario_chunks``), the
    navigator takes each chunk as it comes (``daq.post.postprocess.navigate_chunks``), and
    ``out`` (a path) gets :func:`write_csv`'s columns as the samples become final.
    ``gnss``: the keywords of :func:`simulate_gnss` (quality, rate_hz, ...): the
    receiver's fixes handed to the navigator at their time (``daq.post.gnssfile``), the
    figures' ``gnss`` its counts and ``_gnss`` the epochs. ``sinks``: more of
    ``navigate_chunks``'; ``probes`` [(t, call(nav))]: more aids (a study's look at the
    navigator at a time); ``marks``: navigated instead of the simulation's (``[]``: a
    survey without a button). ``known_ends``: the survey starts on its origin and ends
    on a known point, the last stay (its true position, ``DEFAULT_SIGMA``), and is
    adjusted as a whole on it (``daq.post.adjust``): the corrected columns are the
    adjusted trajectory, the figures' ``adjustment`` its stops and closure (``stops``:
    the stops' figures without the closure too). Returns (the simulation's chunks, the
    marks navigated, the figures)."""
    from daq.post.postprocess import navigate_chunks
    from daq.record.tables import SampleTable, rechunk
    from hal.sim import simulate_scenario_chunks
    from ins.marks import check_marks

    scenario = scenario or Scenario()
    overrides, imu = sensors(nav, scenario)
    sim = simulate_scenario_chunks(scenario, earth=nav.earth(), **overrides)
    nav = nav.replace(imu=imu)
    if marks is not None:
        pass
    elif auto_marks:
        from ins.stationarity import auto_marks_stream

        marks = auto_marks_stream((c.samples for c in sim), nav)
    else:
        marks = [(k, min(max(t + mark_error, 0.0), sim.duration)) for k, t in sim.marks]
    marks = check_marks(marks, 0.0, sim.duration)

    known, t_end = None, math.nan
    if known_ends:
        from daq.post.adjust import adjust_config

        nav = adjust_config(nav)
        known = {}  # END, filled from the truth when its chunk is made
        stop_t = [t for k, t in marks if k == Mark.STOP]
        t_end = min(stop_t[-1] + END_SETTLE, sim.duration) if stop_t else math.nan

    def points(c):
        t = c.samples[:, 0]
        if not (t[0] <= t_end <= t[-1]):
            return []
        k = int(np.searchsorted(t, t_end))
        known["END"] = KnownPoint("END", c.truth.r[k].copy())
        return [("END", float(t[k]))]

    def chunks():
        # the navigator in run_survey's batches, so that a survey streamed is the survey
        # processed whole (simulate_survey) to the bit
        yield from rechunk(
            (
                SampleTable(
                    c.samples, [], c.truth.r, points(c), extra={"raw": c.samples, "q": c.truth.q}
                )
                for c in sim
            ),
            BATCH,
        )

    sinks = list(sinks)
    if known_ends or stops:
        from daq.post.adjust import StopsSink

        adjusted = StopsSink(known)
        sinks.append(adjusted)
    if out is not None:
        sinks.append(_CsvSink(out, marks))
    aids, fixes, epochs = list(probes), None, None
    if gnss is not None:
        from daq.post.gnssfile import FileFixes
        from hal.gnss.config import GnssConfig

        g = dict(gnss)
        epochs = simulate_gnss(nav, sim, **g)
        lat, lon, h = gnss_origin(nav)
        origin = nav.origin.model_copy(update={"latitude": lat, "longitude": lon, "height": h})
        fixes = FileFixes(
            epochs.fixes(),
            GnssConfig(lever_arm=tuple(g.get("lever_arm", (0, 0, 0)))),
            origin,
            sim.rate,
        )
        aids += fixes.aids()
    summary_ = SimSummarySink(sim.marks, sim.route.length)
    figures, _ = navigate_chunks(
        chunks(),
        nav,
        marks,
        known,
        sinks=sinks,
        summary=summary_,
        earth=sim.earth,
        rate_hz=sim.rate,
        aids=aids,
    )
    if known_ends or stops:
        figures["adjustment"] = adjusted.summary()
        figures["_stops"] = adjusted.stops
        figures["problems"] = adjusted.problems() + figures["problems"]
    if fixes is not None:
        figures["gnss"] = {
            "quality": epochs.quality,
            "epochs": len(epochs),
            "outage_epochs": int((~epochs.ok).sum()),
            **fixes.counts,
        }
        figures["_gnss"] = epochs
    marks = [(str(k), t) for k, t in marks]
    return sim, marks, figures


class _CsvSink:
    """:func:`write_csv`'s columns, written as the samples become final."""

    def __init__(self, path, marks) -> None:
        from daq.record.tables import TableWriter

        self._w = TableWriter(path)
        self._marks = marks
        self._next = 0  # the first mark not yet placed

    def rows(self, done, truth) -> None:
        st, raw, q = done.states, done.extra["raw"], done.extra["q"]
        mark_col = np.full(len(st), "", dtype=object)
        # each mark on the first sample at or after it (the marks are within the data)
        while self._next < len(self._marks):
            kind, t = self._marks[self._next]
            k = int(np.searchsorted(raw[:, 0], t - 1e-9))
            if k >= len(st):
                break
            mark_col[k] = str(kind)
            self._next += 1
        self._w.write(_columns(raw, mark_col, truth, q, st, done.pos))

    def close(self) -> None:
        self._w.close()


def _columns(samples, mark_col, true_r, true_q, st, corrected) -> dict:
    """The columns of a simulated survey's file: samples and marks (what replay takes),
    truth, the real-time and corrected estimates, attitudes, segment and phase."""
    cols = {name: samples[:, i] for i, name in enumerate(SAMPLE_COLUMNS)}
    cols["mark"] = mark_col
    for i, c in enumerate("xyz"):
        cols[f"{c}_true"] = true_r[:, i]
    for i, c in enumerate("xyz"):
        cols[c] = st.pos[:, i]
    for i, c in enumerate("xyz"):
        cols[f"{c}_corrected"] = corrected[:, i]
    eul = st.euler()
    true_eul = euler_from_quat(true_q)
    for i, c in enumerate(("roll", "pitch", "yaw")):
        cols[c] = eul[:, i]
        cols[f"{c}_true"] = true_eul[:, i]
    cols["segment"] = st.segment
    cols["moving"] = st.moving.astype(int)
    cols["valid"] = st.valid.astype(int)
    return cols


def write_csv(path, sim, marks, result) -> None:
    """:func:`stream_survey`'s file of a whole survey: the same sink, fed once."""
    from ins.stitch import Stitched

    st = result.states
    sink = _CsvSink(path, marks)
    sink.rows(
        Stitched(
            0, st, result.corrected, st.sigma_h, st.sigma_v, {"raw": sim.samples, "q": sim.truth.q}
        ),
        sim.truth.r,
    )
    sink.close()
