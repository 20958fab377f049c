"""The post-processed trajectory of a survey, from a recording or from a file of samples.

One builder for both: :class:`TrackBuilder` is a pipeline observer (``daq.daemon.pipeline``)
that keeps the samples it is given and, as each corrected segment comes (and comes again,
republished after a known point), replaces their positions and sigmas by the segment's;
the stay after a stop is held at the stop's corrected position (as ``ins.survey.stitch``
does). What it gives is a :class:`daq.outputs.export.Track`: in Σ(XYZ) (X magnetic north, Y
west, Z up, m from the start point), with UTC, sigmas, segment, validity, velocity (m/s),
attitude (roll, pitch, heading in degrees, heading clockwise from magnetic north) and
phase per sample, the stops and the known points with their estimates.

- :func:`track_from_recording`: a survey directory of ``insd run``, replayed through the
  daemon's pipeline exactly as ``insd replay`` does (``daq.post.playback``).
- :func:`track_from_file`: a CSV (or other table) of samples, navigated as ``insd
  replay FILE`` does (``daq.post.postprocess.navigate_file``, streamed), its final samples
  fed to the same builder; :class:`TrackFileSink` writes every sample of it instead.

``rate_hz`` keeps the first sample of each 1/rate_hz of board time (and the last one);
None or 0 keeps every sample. Memory is what is kept: about 170 bytes a kept sample.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from daq.outputs.export import Track
from daq.outputs.geodesy import Origin
from ins.buffers import enlarged
from ins.knownpoints import DEFAULT_SIGMA
from ins.marks import Phase

_FIELDS = {  # name: (columns, dtype)
    "t": (1, np.float64),
    "utc": (1, np.float64),
    "pos": (3, np.float64),
    "vel": (3, np.float64),
    "att": (3, np.float64),
    "sigma_h": (1, np.float64),
    "sigma_v": (1, np.float64),
    "segment": (1, np.int64),
    "valid": (1, np.bool_),
    "phase": (1, np.uint8),
}


class TrackBuilder:
    """Collects one survey's trajectory from the pipeline's observer calls (see module
    doc); :meth:`track` hands it out."""

    def __init__(self, rate_hz: float | None = None):
        if rate_hz is not None and not (rate_hz >= 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz: must be a number of Hz >= 0, not {rate_hz!r}")
        self.rate_hz = rate_hz or None
        self._cap = 0
        self._n = 0
        self._a: dict[str, np.ndarray] = {}
        self._grow(4096)
        self._last_tick = -math.inf
        self._tail: dict | None = None  # the latest sample not kept by the rate
        self.stops: dict[int, tuple[float, np.ndarray]] = {}  # index -> (t_stop, end)
        self._held: tuple[int, np.ndarray] | None = None  # (segment, end) of the latest stop
        self.known_points: list[tuple[str, float, np.ndarray]] = []
        self.known_sigma: list[float] = []  # m, each known point's 1-sigma as given

    def _grow(self, cap: int) -> None:
        """Room for ``cap`` rows (``ins.buffers.enlarged``: in place where it can)."""
        new = {}
        for name, (cols, dtype) in _FIELDS.items():
            a = self._a.pop(name, None)
            if a is None:
                new[name] = np.empty((cap,) if cols == 1 else (cap, cols), dtype)
            else:
                new[name] = enlarged(a, cap, self._n)
        self._a, self._cap = new, cap

    # -- the pipeline's observer calls ----------------------------------------------
    def states(self, st, valid, utc) -> None:
        n = len(st)
        if n == 0:
            return
        if self.rate_hz is None:
            keep = np.arange(n)
        else:
            tick = np.floor(st.t * self.rate_hz + 1e-6)
            prev = np.maximum.accumulate(np.concatenate([[self._last_tick], tick]))[:-1]
            keep = np.flatnonzero(tick > prev)
            self._last_tick = max(self._last_tick, float(np.nanmax(tick)))
            if keep.size == 0 or keep[-1] != n - 1:
                self._tail = self._rows(st, valid, utc, np.array([n - 1]))
            else:
                self._tail = None
        if keep.size:
            self._append(self._rows(st, valid, utc, keep))

    def segment(self, seg) -> None:
        """A corrected segment (or a republished one): its samples take its positions and
        sigmas; the samples of its stay, kept or to come, its end."""
        a, n = self._a, self._n
        if len(seg.t) == 0:
            return
        t = a["t"][:n]
        lo = int(np.searchsorted(t, seg.t[0] - 1e-9))
        hi = int(np.searchsorted(t, seg.t[-1] + 1e-9))
        j = np.clip(np.searchsorted(seg.t, t[lo:hi] - 1e-9), 0, len(seg.t) - 1)
        a["pos"][lo:hi] = seg.pos[j]
        if seg.sigma_h is not None:
            a["sigma_h"][lo:hi] = seg.sigma_h[j]
        if seg.sigma_v is not None:
            a["sigma_v"][lo:hi] = seg.sigma_v[j]
        end = np.array(seg.pos[-1], float)
        stay = hi + np.flatnonzero(a["segment"][hi:n] == seg.index)
        a["pos"][stay] = end
        self.stops[int(seg.index)] = (float(seg.t_stop), end)
        if self._held is None or seg.index >= self._held[0]:
            self._held = (int(seg.index), end)

    def add_stop(self, index: int, t_stop: float, end) -> None:
        """A stop of rows given already corrected (``ins.stitch``): listed, nothing
        moved."""
        self.stops[int(index)] = (float(t_stop), np.array(end, float))

    def known_point(self, name: str, t: float, r, sigma: float = DEFAULT_SIGMA) -> None:
        """A known point stood on at ``t`` (s): its name, coordinates ``r`` (m, fixed
        frame) and 1-sigma ``sigma`` (m); a loop closure as ``same:N`` with the earlier
        stop's coordinates."""
        self.known_points.append((str(name), float(t), np.asarray(r, float).reshape(3)))
        self.known_sigma.append(float(sigma))

    # -- internals ----------------------------------------------------------------------
    def _rows(self, st, valid, utc, idx) -> dict:
        att = attitude_deg(st.quat[idx]) if hasattr(st, "quat") else np.zeros((idx.size, 3))
        pos = np.array(st.pos[idx], float)
        if self._held is not None:  # the stay after the latest stop: held at its end
            pos[np.asarray(st.segment[idx]) == self._held[0]] = self._held[1]
        return {
            "t": st.t[idx],
            "utc": np.asarray(utc, float)[idx],
            "pos": pos,
            "vel": st.vel[idx],
            "att": att,
            "sigma_h": st.sigma_h[idx],
            "sigma_v": st.sigma_v[idx],
            "segment": st.segment[idx],
            "valid": np.asarray(valid, bool)[idx],
            "phase": st.phase[idx],
        }

    def _append(self, rows: dict) -> None:
        m = len(rows["t"])
        if self._n + m > self._cap:
            # by a quarter: what is allocated and not yet kept stays small for a day
            self._grow(max(self._cap + self._cap // 4, self._n + m))
        for name, v in rows.items():
            self._a[name][self._n : self._n + m] = v
        self._n += m

    # -- the result ---------------------------------------------------------------------
    def track(self, origin: Origin | None = None, meta: dict | None = None) -> Track:
        """The trajectory so far (the last sample included), with its stops and known
        points (the estimate at each: the corrected position at its time). Its arrays
        are the builder's own (a day's track is not copied): what the builder is given
        after may change them."""
        if self._tail is not None:
            self._append(self._tail)
            self._tail = None
        n, a = self._n, self._a
        t, pos = a["t"][:n], a["pos"][:n]
        stops = [(i, ts, end) for i, (ts, end) in sorted(self.stops.items())]
        known = []
        for name, tk, r in self.known_points:
            k = min(int(np.searchsorted(t, tk - 1e-9)), n - 1)
            known.append((name, tk, r, pos[k] if n else np.full(3, np.nan)))
        return Track(
            t=t,
            xyz=pos,
            utc=a["utc"][:n],
            sigma_h=a["sigma_h"][:n],
            sigma_v=a["sigma_v"][:n],
            segment=a["segment"][:n],
            valid=a["valid"][:n],
            vel=a["vel"][:n],
            att=a["att"][:n],
            phase=a["phase"][:n],
            stops=stops,
            known_points=known,
            origin=origin,
            meta=dict(meta or {}),
        )


def attitude_deg(quat: np.ndarray) -> np.ndarray:
    """(n, 3) roll, pitch and heading in degrees, heading clockwise from magnetic north in
    [0, 360), of body-to-fixed quaternions (n, 4)."""
    from daq.daemon.pipeline import RAD2DEG
    from ins.attitude import euler_from_quat

    eul = euler_from_quat(quat)
    return np.column_stack(
        [eul[:, 0] * RAD2DEG, eul[:, 1] * RAD2DEG, (-eul[:, 2] * RAD2DEG) % 360.0]
    )


def track_piece(done, origin: Origin | None = None) -> Track:
    """The rows of a stitched piece of a survey (``ins.stitch.Stitched``) as a Track:
    corrected positions and 1-sigma, UTC unknown (a file of samples has board time
    only)."""
    st = done.states
    return Track(
        t=st.t,
        xyz=done.pos,
        utc=np.full(len(st), np.nan),
        sigma_h=done.sigma_h,
        sigma_v=done.sigma_v,
        segment=st.segment,
        valid=st.valid,
        vel=st.vel,
        att=attitude_deg(st.quat),
        phase=st.phase,
        origin=origin,
    )


def geo_origin(origin) -> Origin | None:
    """The navigation's origin as ``daq.outputs.geodesy.Origin`` (grid checked by PROJ), or None
    when it is not on the map (no longitude)."""
    if origin is None or not origin.geodetic:
        return None
    if isinstance(origin, Origin):
        return origin
    return Origin.model_validate(origin.model_dump(include=origin.model_fields_set))


def _nav_meta(nav) -> dict:
    keep = ("strategy", "bias_correction", "gravity", "nhc", "max_history", "refine_marks")
    d = nav.model_dump(mode="json")
    out = {k: d[k] for k in keep if k in d}
    for k in ("imu", "noise"):
        if k in d:
            out[k] = d[k]
    return out


def recording_meta(setup, path) -> dict:
    """What a recording says about its survey's instrument and settings."""
    meta = setup.meta
    return {
        "survey": meta.get("survey"),
        "source": meta.get("source"),
        "rate_hz": meta.get("rate_hz"),
        "insd": meta.get("insd"),
        "recording": Path(path).name,
        **_nav_meta(setup.config.navigation),
    }


def track_from_recording(
    path, rate_hz: float | None = None, navigation: dict | None = None
) -> Track:
    """The trajectory of one recorded survey (a directory of ``insd run``): the daemon's
    pipeline replayed exactly, observed by a :class:`TrackBuilder`; with ``navigation``
    (fields of ``[navigation]``) over the recording's, navigated again as ``insd replay``
    does with the navigation flags."""
    from daq.post.playback import replay_messages, replay_setup

    setup = replay_setup(path, navigation=navigation)
    builder = TrackBuilder(rate_hz)
    for _ in replay_messages(path, topics=(), observers=[builder], setup=setup):
        pass
    return recording_track(builder, setup, path)


def recording_track(builder: TrackBuilder, setup, path) -> Track:
    """The track a builder collected from a recording's replay, placed on the Earth and
    labelled as the recording says."""
    return builder.track(geo_origin(setup.config.navigation.origin), recording_meta(setup, path))


class TrackFileSink:
    """A sink of ``daq.post.postprocess.navigate_file`` that writes every final sample to a
    ``daq.outputs.export.TrackWriter`` as it comes (nothing of the survey kept)."""

    def __init__(self, writer, origin: Origin | None = None) -> None:
        self.writer, self.origin = writer, origin

    def rows(self, done, truth) -> None:
        self.writer.write(track_piece(done, self.origin))


class TrackBuilderSink:
    """A sink of ``daq.post.postprocess.navigate_file`` that keeps the final samples at a
    builder's rate, the stops and the known points: a :class:`Track` of the survey."""

    def __init__(self, builder: TrackBuilder, known_points: dict | None = None) -> None:
        self.builder, self.known_points = builder, known_points

    def rows(self, done, truth) -> None:
        from ins.results import StateBlock

        st = done.states
        corrected = StateBlock(
            st.t,
            done.pos,
            st.vel,
            st.quat,
            st.segment,
            st.phase,
            st.valid,
            st.flags,
            done.sigma_h,
            done.sigma_v,
        )
        self.builder.states(corrected, st.valid, np.full(len(st), np.nan))

    def segment(self, seg) -> None:
        self.builder.add_stop(seg.index, seg.t_stop, seg.pos[-1])

    def points(self, points) -> None:
        for name, tk in points:
            p = self.known_points[name]
            self.builder.known_point(name, tk, p.r, p.sigma)


def track_from_file(
    path,
    nav,
    auto_marks: bool = False,
    known_points=None,
    rate_hz: float | None = None,
    name: str = "",
) -> Track:
    """The trajectory of a table of samples (``daq.record.tables``) navigated with ``nav``
    (``ins.config.NavConfig``) as ``insd replay FILE`` does, streamed: what is kept is
    the track at ``rate_hz`` (about 170 bytes a kept sample). UTC is unknown (NaN): a
    file of samples carries board time only."""
    from daq.post.postprocess import navigate_file

    sink = TrackBuilderSink(TrackBuilder(rate_hz), known_points)
    # a track has no truth: a simulated file's is left unread
    out, reader = navigate_file(path, nav, auto_marks, known_points, [sink], truth=False)
    info = {"file": name, "samples": out["samples"], **_nav_meta(nav)}
    track = sink.builder.track(geo_origin(nav.origin), info)
    problems = reader.notes + out["problems"]
    if problems:
        track.meta["problems"] = list(problems)
    return track


def phase_names(phase: np.ndarray) -> np.ndarray:
    """Phase codes (ins.marks.Phase) as their names."""
    names = np.array([Phase(i).label for i in range(len(Phase))], dtype=object)
    return names[np.asarray(phase, int)]


class LiveTrackBuilder(TrackBuilder):
    """The trajectory as the daemon published it live (``insd replay --live-out``): the
    navigator's state of every sample as it came, before any smoothing; a corrected
    segment lists its stop and moves nothing."""

    def segment(self, seg) -> None:
        if len(seg.t):
            self.add_stop(seg.index, seg.t_stop, seg.pos[-1])


class LiveTrackFileSink(TrackFileSink):
    """:class:`TrackFileSink` of the real-time states (``insd replay FILE --live-out``):
    each sample's position and 1-sigma as the navigator gave them when it came, not the
    corrected ones."""

    def rows(self, done, truth) -> None:
        st = done.states
        self.writer.write(
            Track(
                t=st.t,
                xyz=st.pos,
                utc=np.full(len(st), np.nan),
                sigma_h=st.sigma_h,
                sigma_v=st.sigma_v,
                segment=st.segment,
                valid=st.valid,
                vel=st.vel,
                att=attitude_deg(st.quat),
                phase=st.phase,
                origin=self.origin,
            )
        )
