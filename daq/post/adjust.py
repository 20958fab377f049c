"""The survey adjusted as a whole (``insd adjust``): every traverse between known points
smoothed at once.

The smoother (``ins.strategies.smoothing``) keeps ``max_history`` seconds of its filter's
epochs so that a known point's closure can be spread back over them; the daemon keeps
60 s. Adjusting in the office keeps them all back to the previous known point (the
anchor: ``max_history = inf``), so the closure at a control point reaches the whole
traverse before it: the heading and gyro-bias drift that no stop observes is corrected
at every stop in between, as the classic inertial survey systems adjusted a traverse
between two control points. What grows with the traverse (the filter's epochs, the
samples' nominal, the samples held until the closure: 0.4 kB a sample) lies in files of
a temporary directory (:func:`records`, ``daq.post.spill``), so an eight-hour day closed
only at its ends adjusts in bounded memory.

:class:`StopsSink` collects from the final trajectory what the survey is for, the stops
(a row per stay: its mean corrected position and 1-sigma) and each known point's
closure: the misclosure before adjustment (the real-time position where the crew stood
on it, against its coordinates, with the real-time 1-sigma), its test, and the residual
after. A misclosure beyond its chi-square bound is a blunder (a wrong point, a mistaken
mark) and is said as a problem.
"""

from __future__ import annotations

import csv
import math

import numpy as np

from ins.config import KNOWN_POINT_GATE, NavConfig
from ins.knownpoints import parse_same
from ins.marks import Phase

#: s of history the adjustment keeps: the whole traverse back to the previous known point
WHOLE_TRAVERSE = 1e9

#: chi-square, 3 degrees, 99.9 %: a misclosure's test beyond it is a blunder (the
#: filter's own gate on a known point's innovation, ``navigation.known_point_gate``)
CLOSURE_BOUND = KNOWN_POINT_GATE


def records(in_memory: bool = False):
    """Where the adjustment keeps the traverse (a context manager giving an
    ``ins.buffers.Store``): files in a temporary directory (``daq.post.spill``), or
    memory."""
    import contextlib

    if in_memory:
        from ins.buffers import MEMORY

        return contextlib.nullcontext(MEMORY)
    from daq.post.spill import DiskStore

    return DiskStore()


def adjust_config(nav: NavConfig) -> NavConfig:
    """``nav`` with the whole traverse kept for the closures (``max_history``)."""
    return nav.replace(max_history=WHOLE_TRAVERSE)


class StopsSink:
    """A sink of ``daq.post.postprocess.navigate_chunks``: the stays of the final
    trajectory (fixed frame, m) and the known points' closures."""

    def __init__(self, known_points: dict | None = None) -> None:
        self.known_points = known_points if known_points is not None else {}
        self.stops: list[dict] = []
        self.closures: list[dict] = []
        self.loops: list[dict] = []  # loop closures (same:N), reported in summary()
        self._cur: dict | None = None  # the stay being summed
        self._pending: list[tuple[str, float]] = []  # points not yet reached

    def points(self, points) -> None:
        self._pending += list(points)

    def rows(self, done, truth) -> None:
        st = done.states
        n = len(done)
        if not n:
            return
        t = st.t
        stopped = np.asarray(st.phase) == int(Phase.STOPPED)
        seg = np.asarray(st.segment)
        # runs of one stay (stopped, one segment number) or of motion
        key = np.where(stopped, seg, -1)
        edges = np.flatnonzero(np.diff(key)) + 1
        for k, j in zip(np.r_[0, edges], np.r_[edges, n], strict=True):
            if not stopped[k]:
                self._close()
                continue
            cur = self._cur
            if cur is not None and cur["segment"] != int(seg[k]):
                self._close()
                cur = None
            if cur is None:
                cur = self._cur = {
                    "segment": int(seg[k]),
                    "t_stop": float(t[k]),
                    "n": 0,
                    "pos": np.zeros(3),
                    "sh": 0.0,
                    "sv": 0.0,
                    "truth": np.zeros(3),
                    "has_truth": truth is not None,
                }
            cur["t_go"] = float(t[j - 1])
            cur["n"] += int(j - k)
            cur["pos"] += done.pos[k:j].sum(axis=0)
            cur["sh"] += float(np.sum(done.sigma_h[k:j]))
            cur["sv"] += float(np.sum(done.sigma_v[k:j]))
            if truth is not None:
                cur["truth"] += np.asarray(truth[k:j]).sum(axis=0)
            if j < n:
                self._close()
        # the known points reached in this piece: their real-time state (before the
        # update, which comes at the next epoch at rest) and their corrected one
        while self._pending and self._pending[0][1] <= t[-1]:
            name, tp = self._pending.pop(0)
            i = min(int(np.searchsorted(t, tp)), n - 1)
            self._closure(
                name,
                tp,
                st.pos[i],
                st.sigma_h[i],
                st.sigma_v[i],
                done.pos[i],
                done.sigma_h[i],
                done.sigma_v[i],
            )

    def close(self) -> None:
        self._close()

    def _close(self) -> None:
        cur, self._cur = self._cur, None
        if cur is None or not cur["n"]:
            return
        m = cur["n"]
        row = {
            "stop": len(self.stops) + 1,
            "t_stop": cur["t_stop"],
            "t_go": cur["t_go"],
            "northing": cur["pos"][0] / m,
            "westing": cur["pos"][1] / m,
            "elevation": cur["pos"][2] / m,
            "sigma_h": cur["sh"] / m,
            "sigma_v": cur["sv"] / m,
            "point": "",
        }
        if cur["has_truth"]:
            tr = cur["truth"] / m
            row |= {
                "x_true": tr[0],
                "y_true": tr[1],
                "z_true": tr[2],
                "err_h": math.hypot(row["northing"] - tr[0], row["westing"] - tr[1]),
                "err_v": abs(row["elevation"] - tr[2]),
            }
        self.stops.append(row)
        for c in self.closures:
            self._link(c, row)

    @staticmethod
    def _link(c: dict, row: dict) -> None:
        """A point stood on names its stop, and the stop the point."""
        if not c.get("stop") and row["t_stop"] <= c["t"] <= row["t_go"]:
            c["stop"] = row["stop"]
            row["point"] = c["name"]

    def _closure(self, name, tp, live, lsh, lsv, adj, ash, asv) -> None:
        same = parse_same(name)
        if same is not None:  # its stop's final coordinates are known at the end
            self.loops.append(
                {
                    "name": name,
                    "stop_same": same.stop,
                    "t": float(tp),
                    "_live": np.array(live, float),
                    "_adj": np.array(adj, float),
                    "sigma_h_before": float(lsh),
                    "sigma_v_before": float(lsv),
                }
            )
            return
        p = self.known_points.get(name)
        if p is None:
            return
        r, sp = np.asarray(p.r, float), float(p.sigma)
        dh = math.hypot(live[0] - r[0], live[1] - r[1])
        dv = float(live[2] - r[2])
        # sigma_h is the root of the two horizontal variances: 2 dh^2 / (sh^2 + 2 sp^2)
        # is chi-square of 2 degrees, the vertical's of 1
        test = (
            2.0 * dh * dh / (lsh * lsh + 2.0 * sp * sp) + dv * dv / (lsv * lsv + sp * sp)
            if np.isfinite(lsh) and np.isfinite(lsv)
            else math.nan
        )
        self.closures.append(
            {
                "name": name,
                "t": float(tp),
                "sigma": sp,
                "misclosure_h": dh,
                "misclosure_v": dv,
                "sigma_h_before": float(lsh),
                "sigma_v_before": float(lsv),
                "test": test,
                "bound": CLOSURE_BOUND,
                "residual_h": math.hypot(adj[0] - r[0], adj[1] - r[1]),
                "residual_v": float(adj[2] - r[2]),
                "sigma_h_after": float(ash),
                "sigma_v_after": float(asv),
            }
        )
        for row in self.stops:
            self._link(self.closures[-1], row)

    def _loop(self, c: dict) -> dict:
        """A loop closure's report: where the survey stood at it before adjustment
        against its stop's adjusted coordinates, and after."""
        out = {k: v for k, v in c.items() if not k.startswith("_")}
        n = c["stop_same"]
        if not 1 <= n <= len(self.stops):
            return out | {"misclosure_h": None}
        s = self.stops[n - 1]
        r = np.array([s["northing"], s["westing"], s["elevation"]])
        live, adj = c["_live"], c["_adj"]
        return out | {
            "misclosure_h": math.hypot(*(live[:2] - r[:2])),
            "misclosure_v": float(live[2] - r[2]),
            "residual_h": math.hypot(*(adj[:2] - r[:2])),
            "residual_v": float(adj[2] - r[2]),
        }

    # ------------------------------------------------------------------ results
    def problems(self) -> list[str]:
        """A closure beyond its bound: a blunder, said."""
        return [
            f"known point {c['name']} at t={c['t']:.3f} s: misclosure "
            f"{c['misclosure_h']:.3f} m horizontally, {c['misclosure_v']:+.3f} m "
            f"vertically against the survey's 1-sigma {c['sigma_h_before']:.3f} / "
            f"{c['sigma_v_before']:.3f} m and the point's {c['sigma']:.3f} m: "
            f"chi-square {c['test']:.1f} beyond {c['bound']:g} (3 degrees, 99.9 %): a "
            "blunder? (a wrong point or coordinates, a mistaken mark)"
            for c in self.closures
            if c["test"] > c["bound"]
        ]

    def summary(self) -> dict:
        """The stops' figures (with truth: their largest and median horizontal error and
        normalised errors squared, expectation 2 and 1) and the closures."""
        out: dict = {
            "stops": len(self.stops),
            "closures": self.closures,
            "loops": [self._loop(c) for c in self.loops],
        }
        with_truth = [s for s in self.stops if "err_h" in s]
        if with_truth:
            eh = np.array([s["err_h"] for s in with_truth])
            ev = np.array([s["err_v"] for s in with_truth])
            sh = np.array([s["sigma_h"] for s in with_truth])
            sv = np.array([s["sigma_v"] for s in with_truth])
            ok = (sh > 0) & (sv > 0) & np.isfinite(sh) & np.isfinite(sv)
            out |= {
                "stops_max_h": float(eh.max()),
                "stops_median_h": float(np.median(eh)),
                "stops_max_v": float(ev.max()),
                "stops_nees_h": float(np.mean(2 * eh[ok] ** 2 / sh[ok] ** 2)) if ok.any() else None,
                "stops_nees_v": float(np.mean(ev[ok] ** 2 / sv[ok] ** 2)) if ok.any() else None,
            }
        return out


STOP_COLUMNS = (
    "stop",
    "t_stop",
    "t_go",
    "northing",
    "westing",
    "elevation",
    "sigma_h",
    "sigma_v",
    "point",
    "x_true",
    "y_true",
    "z_true",
    "err_h",
    "err_v",
)


def write_stops(path, stops: list[dict]) -> None:
    """The table of stops (CSV): their adjusted coordinates, m (fixed frame: X north, Y
    west, Z up), and 1-sigma, m; the truth and errors where the survey had truth."""
    cols = [c for c in STOP_COLUMNS if any(c in s for s in stops)] or list(STOP_COLUMNS[:9])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(cols)
        for s in stops:
            w.writerow([_cell(s.get(c, "")) for c in cols])


def _cell(v):
    if isinstance(v, float):
        return f"{v:.4f}" if abs(v) < 1e6 else f"{v:.6g}"
    return v


def adjust_recording(path, navigation: dict | None = None, strict: bool = False):
    """A recording of ``insd run`` (one survey's directory) replayed with the whole
    traverse kept (``navigation``: more fields of ``[navigation]``): (the replay's
    summary, the adjusted track, the :class:`StopsSink` of its stops and closures). The
    recording keeps each known point's coordinates and sigma as the crew gave them, and
    each loop closure (``same:N``) as the stop it named."""
    from types import SimpleNamespace

    from daq.post.playback import summarize
    from daq.post.trajectory import LiveTrackBuilder, TrackBuilder, recording_track
    from ins.knownpoints import KnownPoint

    builder, live = TrackBuilder(), LiveTrackBuilder()
    nav = {**(navigation or {}), "max_history": WHOLE_TRAVERSE}
    out = summarize(path, [builder, live], strict, navigation=nav)
    track = recording_track(builder, out["_setup"], path)
    lt = live.track()
    points = {
        k[0]: KnownPoint(k[0], k[2], s)
        for k, s in zip(track.known_points, builder.known_sigma, strict=True)
        if parse_same(k[0]) is None
    }
    sink = StopsSink(points)
    sink.points([(k[0], k[1]) for k in track.known_points])
    n = min(len(track.t), len(lt.t))
    if n:
        states = SimpleNamespace(
            t=track.t[:n],
            pos=lt.xyz[:n],
            sigma_h=lt.sigma_h[:n],
            sigma_v=lt.sigma_v[:n],
            phase=track.phase[:n],
            segment=track.segment[:n],
        )
        sink.rows(_Piece(states, track.xyz[:n], track.sigma_h[:n], track.sigma_v[:n]), None)
    sink.close()
    return out, track, sink


class _Piece:
    """A stitched piece's face (``ins.stitch.Stitched``) over a whole track."""

    def __init__(self, states, pos, sigma_h, sigma_v) -> None:
        self.states, self.pos, self.sigma_h, self.sigma_v = states, pos, sigma_h, sigma_v

    def __len__(self) -> int:
        return len(self.pos)
