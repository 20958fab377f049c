"""One survey's processing, frames in, messages out: the part live and replay share.

``Pipeline.feed(block)`` records the frames, calibrates them, derives board-input
marks, runs the navigator and emits ``pos`` (decimated by the sample counter, so
the same samples are published live and in replay) and ``seg`` messages.
``Pipeline.software_mark`` records a mark with its stream position before handing
it to the navigator. Nothing here reads a clock: given the same records it gives
the same messages, bit for bit (the navigator is batch-invariant).

Each sample's UTC is its board counter mapped to the host clock by the survey's own
clock fit (``hal.clocksync``, fed with each block's last counter and receipt time,
so replay fits the same line), plus the host's UTC offset at the survey's start; it
never decreases.
With an origin on the Earth every ``pos`` carries WGS84 latitude, longitude and
ellipsoidal height (and the grid's easting and northing when one is configured),
through ``daq.outputs.geodesy``.

GNSS fixes (``gnss_fix``, from the daemon's GNSS source) are recorded at their stream
position and handed to the navigator by a ``daq.daemon.gnss.GnssBridge`` (placed on the
sample timebase by this clock fit, dropped when too old, the first one the origin on
the Earth when none is configured); the survey's GNSS state is ``gnss_status()``.

Observers (``observers``: objects with ``states(st, valid, utc)``, ``segment(seg)``
and ``known_point(name, t, r, sigma)``) see every block of states with its validity
and UTC, every segment and every accepted known point (a loop closure as ``same:N``):
the NMEA output and the export's trajectory builder are two.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from daq.config import POS_RATE_HZ
from daq.daemon.phasecheck import PhaseCheck
from daq.payloads import POS_SCHEMA, EventMsg, Fields, SegMsg
from hal.button import DinButton
from hal.calibration import Calibration
from hal.clocksync import ClockSync
from hal.frames import DEFAULT_RATE_HZ, FrameBlock
from ins.config import NavConfig
from ins.knownpoints import SAME_PREFIX
from ins.marks import PHASE_NAMES, Mark, MarkError, Phase
from ins.navigator import make_navigator

RAD2DEG = 180.0 / math.pi
# s: how far after the last sample a software or GPIO mark may be (it means "now": the
# board's time now runs ahead of the last sample by the read period and the latency)
MARK_AHEAD_S = 1.0


def euler_deg(w: float, x: float, y: float, z: float) -> tuple[float, float, float]:
    """(roll, pitch, yaw) in degrees of one quaternion, by ins.attitude's convention
    (``C_b^f = Rz(yaw) Ry(-pitch) Rx(roll)``), in scalar math: a published sample
    costs ~1 us here instead of ~60 us through the stacked numpy version."""
    roll = math.atan2(2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(min(1.0, max(-1.0, 2.0 * (x * z - w * y))))
    yaw = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    return roll * RAD2DEG, pitch * RAD2DEG, yaw * RAD2DEG


Emit = Callable[[str, object], None]


class Pipeline:
    """Navigation of one survey; messages go to ``emit(topic, msg)``."""

    def __init__(
        self,
        nav_config: NavConfig,
        calibration: Calibration,
        survey: str,
        emit: Emit,
        seq: dict[str, int],
        rate_hz: float = DEFAULT_RATE_HZ,
        pos_rate_hz: float = POS_RATE_HZ,
        button: DinButton | None = None,
        utc_offset: float = 0.0,
        recorder=None,
        observers=(),
        gnss=None,
    ):
        self.nav_config = nav_config
        self.nav = make_navigator(nav_config, rate_hz=rate_hz)
        if button is not None and not button.logic.stopped:
            # the survey before ended after a go (``insd survey new`` on the move): no
            # standstill to align on until the button's next press, a stop
            self.nav.started_moving()
        # a stop's smoothing (20 to 40 ms live) runs after the read's positions are out
        self.nav.strategy.lazy_smoothing = True
        self.cal = calibration
        self.survey = survey
        self.emit = emit
        self.seq = seq
        self.rate = rate_hz
        self.step = max(1, int(round(rate_hz / pos_rate_hz)))
        self.button = button
        self.utc_offset = utc_offset
        self.recorder = recorder
        self.observers = list(observers)
        self.clock = ClockSync(rate_hz)
        self._last_utc = -math.inf
        origin = nav_config.origin
        self.origin = origin if origin.geodetic else None
        self.grid = origin.grid if self.origin is not None else None
        self._geo = None  # daq.outputs.geodesy.GeodeticFrame of the origin on the Earth
        if self.origin is not None:
            from daq.outputs.geodesy import geodetic_frame

            self._geo = geodetic_frame(self.origin)
        self.position = 0  # frames fed so far
        self.last_counter: int | None = None
        self.gaps = 0
        self.marks = 0
        self.marks_rejected = 0
        self.segments = 0
        self.state = {
            "t": None,
            "pos": [0.0, 0.0, 0.0],
            "phase": "align",
            "segment": 0,
            "valid": True,
            "sigma_h": math.nan,
        }
        self._samples = np.empty((1024, 7))
        self._gap_t: float | None = None  # a device loss: invalid until the next stop
        self._problems = 0  # navigator problems published so far
        # the board's toggle or two buttons can lose a press in a gap: after one the
        # phase is checked against the data (daq.daemon.phasecheck), and until that agrees no
        # stop makes positions valid again
        lossy = button is not None and button.config.mode in ("toggle", "two-button")
        self.phase_check = PhaseCheck(nav_config, rate_hz) if lossy else None
        self._clear_after = -math.inf  # a stop clears a gap only at or after this (s)
        # GNSS (hal.gnss.config.GnssConfig, or None: the defaults, no source)
        from daq.daemon.gnss import GnssBridge
        from hal.gnss.config import GnssConfig

        self.gnss = GnssBridge(
            gnss or GnssConfig(),
            self.nav,
            rate_hz,
            self.origin,
            self._gnss_event,
            self._origin_from_fix,
        )
        for o in self.observers:
            if hasattr(o, "aid"):  # the NMEA output says what aids the position
                o.aid = self.gnss

    def _next(self, topic: str) -> int:
        s = self.seq[topic]
        self.seq[topic] = s + 1
        return s

    # ------------------------------------------------------------------ marks
    def software_mark(self, kind: str, t: float, source: str = "software") -> tuple[bool, str]:
        """A mark from outside the frames (control socket, GPIO) at board time ``t`` (s):
        recorded, then applied. Returns (accepted, why not)."""
        if self.recorder is not None:
            self.recorder.mark(kind, t, source, self.position)
        return self._mark(kind, t, source)

    def _mark(self, kind: str, t: float, source: str, detail: str = "") -> tuple[bool, str]:
        # a mark from outside the frames means "now": at most MARK_AHEAD_S after the last
        # sample, so a wild time can never wait forever in front of every later mark
        ahead = None if source == "din" else MARK_AHEAD_S
        nav = self.nav
        if (
            kind == Mark.STOP
            and nav.phase == Phase.ALIGN
            and nav.expected_mark == Mark.GO
            and not nav.pending_marks()
        ):
            detail = detail or (
                "while aligning: the alignment's standstill starts again "
                "here (the data before it moved, or was no standstill)"
            )
        try:
            self.nav.mark(kind, t, ahead=ahead)
        except MarkError as e:
            self.marks_rejected += 1
            self._event(kind, t, source, accepted=False, detail=str(e))
            return False, str(e)
        self.marks += 1
        self._event(kind, t, source, detail=detail)
        self._report_problems()
        return True, ""

    def _report_problems(self) -> None:
        """What the navigator noted and carried on from (marks dropped, a known point
        that found no epoch at rest) goes out as a ``problem`` event."""
        problems = self.nav.problems
        while self._problems < len(problems):
            self._event(
                "problem",
                self.state["t"],
                "daemon",
                accepted=False,
                detail=problems[self._problems],
            )
            self._problems += 1

    def _event(self, kind: str, t, source: str, accepted: bool = True, detail: str = "") -> None:
        self.emit(
            "event",
            EventMsg(
                seq=self._next("event"),
                survey=self.survey,
                kind=kind,
                t=t,
                source=source,
                accepted=accepted,
                detail=detail,
            ),
        )

    def relevel(self) -> tuple[bool, str]:
        """Re-level the attitude from the standstill so far (aligning or stopped; heading
        kept). Recorded at its stream position, so replay re-levels at the same sample."""
        if self.recorder is not None:
            self.recorder.event(kind="relevel")
        why = self.nav.relevel_refusal()
        ok = self.nav.relevel()
        detail = "re-levelled" if ok else f"not re-levelled: {why}"
        self._event("relevel", self.state["t"], "software", accepted=ok, detail=detail)
        return ok, detail

    def known_point(self, name: str, r, sigma: float) -> tuple[bool, str]:
        """The trailer stands on control point ``name`` at ``r`` (m, fixed frame) with
        1-sigma ``sigma`` (m): a position update of the smoother at this stop, and the
        segments since the previous one republished. Only while stopped (a pending
        update would otherwise land on whatever stop comes next). Recorded with its
        coordinates at its stream position, accepted or not, so replay does the same."""
        t = self.state["t"]
        x, y, z = (float(v) for v in r)
        if self.recorder is not None:
            self.recorder.event(kind="known-point", name=name, r=[x, y, z], sigma=float(sigma))
        if not self.nav.strategy.takes_known_points:
            ok, detail = False, f"needs strategy 'smoother' (not '{self.nav_config.strategy}')"
        elif self.state["phase"] != "stopped":
            ok, detail = False, f"the trailer is {self.state['phase']}: send it while stopped on it"
        else:
            try:
                self.nav.known_point(r, sigma)
            except ValueError as e:  # a blunder (KnownPointRefused) is also a problem
                ok, detail = False, f"{name}: {e}"
            else:
                px, py, pz = self.state["pos"]
                off = math.hypot(x - px, y - py)
                for o in self.observers:
                    o.known_point(name, t, (x, y, z), float(sigma))
                ok, detail = (
                    True,
                    (
                        f"{name}: N {x:.3f} W {y:.3f} Z {z:.3f} m +- {sigma:g} m, "
                        f"{off:.3f} m horizontally and {z - pz:+.3f} m vertically "
                        f"from the estimate (its 1-sigma {self.state['sigma_h']:.3f} "
                        f"m horizontally)"
                    ),
                )
        self._event("known-point", t, "software", accepted=ok, detail=detail)
        self._report_problems()
        return ok, detail

    def same_as(self, stop: int) -> tuple[bool, str]:
        """A loop closure: the trailer stands where it stood at stop ``stop`` (1, 2, ...:
        the stay after segment ``stop``), its coordinates not known. A position update
        of the smoother at this stop on that stop's coordinates as smoothed so far, and
        the segments since republished, as a known point is; only while stopped.
        Recorded at its stream position, accepted or not, so replay and ``insd adjust``
        do the same (the observers see it as the known point ``same:N``)."""
        t = self.state["t"]
        if self.recorder is not None:
            self.recorder.event(kind="same-as", stop=int(stop))
        name = f"{SAME_PREFIX}{int(stop)}"
        if not self.nav.strategy.takes_known_points:
            ok, detail = False, f"needs strategy 'smoother' (not '{self.nav_config.strategy}')"
        elif self.state["phase"] != "stopped":
            ok, detail = False, f"the trailer is {self.state['phase']}: send it while stopped"
        else:
            try:
                r, sig = self.nav.same_as(int(stop))
            except ValueError as e:  # no such stop yet, or refused as a blunder
                ok, detail = False, str(e)
            else:
                px, py, pz = self.state["pos"]
                sh = math.hypot(sig[0], sig[1])
                for o in self.observers:
                    o.known_point(name, t, tuple(float(v) for v in r), sh)
                ok, detail = (
                    True,
                    (
                        f"same place as stop {int(stop)}: N {r[0]:.3f} W {r[1]:.3f} Z "
                        f"{r[2]:.3f} m +- {sh:.3f} m horizontally, "
                        f"{math.hypot(r[0] - px, r[1] - py):.3f} m horizontally and "
                        f"{r[2] - pz:+.3f} m vertically from the estimate"
                    ),
                )
        self._event("same-as", t, "software", accepted=ok, detail=detail)
        self._report_problems()
        return ok, detail

    def device_gap(self, detail: str = "") -> None:
        """The device vanished (or the link lost frames it cannot count): dead reckoning
        across it is not trustworthy, so positions are published invalid from here to the
        next stop, and the segment it falls in is marked invalid. Recorded at its stream
        position, so replay does the same."""
        if self.recorder is not None:
            self.recorder.event(kind="device-gap", detail=detail)
        t = self.state["t"]
        self._invalidate(-math.inf if t is None else t)
        self.gaps += 1
        self._event("gap", t, "daemon", detail=detail or "device lost: invalid until the next stop")

    def _invalidate(self, t: float) -> None:
        """Positions after ``t`` (s) invalid until the next stop after the phase check
        (if any) has found the phase right."""
        if self._gap_t is None:
            self._gap_t = t
        if self.phase_check is not None:
            self.phase_check.arm(t)
            self._clear_after = math.inf

    # ------------------------------------------------------------------ GNSS
    def gnss_fix(self, fix) -> None:
        """A GNSS fix (``hal.gnss.fix.GnssFix``, with its host ``arrival``) at this
        stream position: placed on the sample timebase by the clock fit, recorded,
        handed on (``daq.daemon.gnss``). Replay records the same fix at the same
        position and so decides the same."""
        fix = self.gnss.place(fix, self.clock, self.utc_offset)
        if self.recorder is not None:
            self.recorder.gnss(fix.to_json())
        t = self.state["t"]
        self.gnss.fix(fix, self.utc_offset, -math.inf if t is None else t)

    def gnss_status(self, utc_now: float | None = None) -> dict:
        return self.gnss.status(utc_now)

    def _gnss_event(self, detail: str, t, accepted: bool = True) -> None:
        self._event("gnss", t, "gnss", accepted=accepted, detail=detail)

    def _origin_from_fix(self, lat: float, lon: float, h: float):
        """No origin on the Earth was configured: the first fix is it (its antenna's
        position, the configured declination kept). From here every ``pos`` carries
        latitude and longitude. The navigator's Earth model keeps the configured
        latitude (gravity, the Earth's rate: set it near the survey's)."""
        from daq.outputs.geodesy import Origin, geodetic_frame

        self.origin = Origin(
            latitude=lat, longitude=lon, height=h, declination=self.nav_config.origin.declination
        )
        self._geo = geodetic_frame(self.origin)
        self._event(
            "gnss",
            self.state["t"],
            "gnss",
            detail=(
                f"origin from the first fix: {lat:.9f} {lon:.9f} h {h:.3f} m (no "
                "navigation.origin longitude configured)"
            ),
        )
        return self.origin

    # ------------------------------------------------------------------ frames
    def feed(self, blk: FrameBlock) -> None:
        n = len(blk)
        if n == 0:
            return
        if self.recorder is not None:
            self.recorder.frames_block(blk)
        if n > self._samples.shape[0]:
            self._samples = np.empty((max(n, 2 * self._samples.shape[0]), 7))
        s = self._samples[:n]
        np.divide(blk.counter, self.rate, out=s[:, 0])
        self.cal.apply_into(blk.counts, s, 1)
        self._check_gap(blk)
        if self.button is not None:
            for m in self.button.process(blk):
                self._mark(m.kind, m.counter / self.rate, m.source)
        st = self.nav.process(s)
        if self.phase_check is not None and self.phase_check.armed:
            self._verify_phase(s, st)
        self._report_problems()
        segs = None
        valid = st.valid
        if self._gap_t is not None:  # this read's validity needs its segments first
            segs = self.nav.pop_segments()
            valid = self._overlay(st, segs)
        self.clock.update(int(blk.counter[-1]), float(blk.host_time[-1]))
        utc = self.clock.counter_to_host(blk.counter) + self.utc_offset
        # never backwards: a refit that steps the line back (by a fraction of a ms live;
        # by seconds when frames come faster than real time) holds the time instead
        np.maximum(utc, self._last_utc, out=utc)
        np.maximum.accumulate(utc, out=utc)
        self._last_utc = float(utc[-1])
        self._publish(blk, st, valid, utc)
        for o in self.observers:
            o.states(st, valid, utc)
        if segs is None:  # the positions are out: a stop's smoothing may run now
            segs = self.nav.pop_segments()
        for seg in segs:
            self._segment(seg)
        self.position += n
        self.gnss.check(self.state["t"])

    def _verify_phase(self, s: np.ndarray, st) -> None:
        """Armed after a gap: a verdict of the data on the phase (daq.daemon.phasecheck) derives
        the lost mark, or resolves the check; either re-synchronises the toggle."""
        if self.nav.pending_marks():
            return  # a mark is on its way: the phase is about to change anyway
        phase = st.phase
        if self.nav.aligning_on_the_move:  # the toggle has it moving: a gap can lose the stop
            phase = np.where(phase == Phase.ALIGN, np.uint8(Phase.MOVING), phase)
        v = self.phase_check.feed(s, phase)
        if v is None:
            return
        if v.kind == "agree":
            self._clear_after = v.t
            self._event(
                "phase-check",
                v.t,
                "detector",
                detail=(
                    f"the data agrees with the survey again (rolling since t={v.since:.3f} s "
                    "while moving): positions valid from the next stop"
                ),
            )
        else:
            was = "stopped" if v.kind == "go" else "moving"
            seen = "rolling" if v.kind == "go" else "at rest"
            self._mark(
                v.kind,
                v.t_mark,
                "detector",
                detail=(
                    f"derived after a gap: the data shows the trailer {seen} since t={v.since:.3f} "
                    f"s while the survey had it {was} (a press lost in the gap?); the button's "
                    f"next press is a {'stop' if v.kind == 'go' else 'go'}"
                ),
            )
        if self.button is not None:  # the toggle's state is the survey's again
            self.button.logic.stopped = (
                self.nav.expected_mark == Mark.GO and not self.nav.aligning_on_the_move
            )

    def _overlay(self, st, segs) -> np.ndarray:
        """Validity with a gap: False until the first stop after it that comes once the
        phase check (if any) has found the phase right."""
        gap_t = self._gap_t
        clear = math.inf
        for seg in segs:
            if seg.t_stop >= gap_t:
                seg.valid = False
                if seg.t_stop >= self._clear_after:
                    clear = min(clear, seg.t_stop)
        valid = st.valid & ((st.t < gap_t) | (st.t > clear))
        if clear < math.inf:
            self._gap_t = None
        return valid

    def _check_gap(self, blk: FrameBlock) -> None:
        c0, c1, n = int(blk.counter[0]), int(blk.counter[-1]), len(blk)
        expect = c0 if self.last_counter is None else self.last_counter + 1
        lost = (c1 - expect + 1) - n
        self.last_counter = c1
        if lost > 0:  # rare: find where, report the first sample after the hole
            self.gaps += 1
            c = blk.counter
            if c0 != expect:
                after = c0
            else:
                after = int(c[int(np.argmax(np.diff(c) > 1)) + 1])
            hole = (lost + 1) / self.rate
            long = hole > self.nav_config.max_gap
            self._event(
                "gap",
                after / self.rate,
                "daemon",
                detail=f"{lost} samples missing before this one"
                + ("; invalid until the next stop" if long else ""),
            )
            if long:  # the trailer may have moved, a press may be lost: as a device loss
                self._invalidate((after - lost - 1) / self.rate)

    def _geodetic(self, pos: list) -> tuple[list, list, list, list, list]:
        """(lat, lon, h, grid easting, grid northing) lists of positions [[x, y, z]] m
        (the published ones); None where there is no origin on the Earth, or no grid."""
        n = len(pos)
        if self._geo is None or n == 0:
            return ([None] * n,) * 5
        # a few a block: point by point (a microsecond each, no arrays made)
        lat, lon, h = (list(c) for c in zip(*[self._geo.point(*r) for r in pos], strict=True))
        if self.grid is None:
            ge = gn = [None] * n
        else:
            from daq.outputs.geodesy import geodetic_to_grid

            ge, gn = (a.tolist() for a in geodetic_to_grid(lat, lon, self.grid))
        return lat, lon, h, ge, gn

    def _publish(self, blk: FrameBlock, st, valid: np.ndarray, utc: np.ndarray) -> None:
        idx = np.flatnonzero(blk.counter % self.step == 0)
        last = len(blk) - 1
        self.state = {
            "t": float(st.t[last]),
            "pos": st.pos[last].tolist(),
            "phase": PHASE_NAMES[int(st.phase[last])],
            "segment": int(st.segment[last]),
            "valid": bool(valid[last]),
            "sigma_h": float(st.sigma_h[last]),
        }
        if idx.size == 0:
            return
        # the published samples' fields at once (a few numpy calls a block, not a few per
        # message), then one message each: a dict in PosMsg's field order (Fields), no
        # model built; all of them sent back to back, so ZeroMQ's I/O thread wakes once
        pos = st.pos[idx].tolist()
        lat, lon, h, ge, gn = self._geodetic(pos)
        cols = zip(
            pos,
            st.vel[idx].tolist(),
            st.quat[idx].tolist(),
            st.t[idx].tolist(),
            blk.counter[idx].tolist(),
            blk.host_time[idx].tolist(),
            utc[idx].tolist(),
            st.phase[idx].tolist(),
            st.segment[idx].tolist(),
            valid[idx].tolist(),
            st.flags[idx].tolist(),
            st.sigma_h[idx].tolist(),
            st.sigma_v[idx].tolist(),
            lat,
            lon,
            h,
            ge,
            gn,
            strict=True,
        )
        msgs = []
        for (x, y, z), (
            vx,
            vy,
            vz,
        ), q, t, counter, ht, u, ph, segment, ok, flags, sh, sv, la, lo, hh, e, n in cols:
            roll, pitch, yaw = euler_deg(*q)
            msgs.append(
                Fields(
                    {
                        "schema": POS_SCHEMA,
                        "seq": self._next("pos"),
                        "survey": self.survey,
                        "t": t,
                        "counter": counter,
                        "host_time": ht,
                        "utc": u,
                        "x": x,
                        "y": y,
                        "z": z,
                        "northing": x,
                        "westing": y,
                        "easting": -y,
                        "elevation": z,
                        "lat": la,
                        "lon": lo,
                        "h": hh,
                        "grid_easting": e,
                        "grid_northing": n,
                        "vx": vx,
                        "vy": vy,
                        "vz": vz,
                        "roll": roll,
                        "pitch": pitch,
                        "heading": (-yaw) % 360.0,
                        "segment": segment,
                        "phase": PHASE_NAMES[ph],
                        "moving": ph == Phase.MOVING,
                        "valid": ok,
                        "flags": flags,
                        "sigma_h": sh if sh == sh else None,
                        "sigma_v": sv if sv == sv else None,
                    }
                )
            )
        for m in msgs:
            self.emit("pos", m)

    def _segment(self, seg) -> None:
        self.segments += 1
        for o in self.observers:
            o.segment(seg)
        k = self.step
        msg = SegMsg(
            seq=self._next("seg"),
            survey=self.survey,
            index=int(seg.index),
            t_go=float(seg.t_go),
            t_stop=float(seg.t_stop),
            v_drift=seg.v_drift.tolist(),
            bias=np.asarray(seg.bias).tolist(),
            valid=bool(seg.valid),
            decimation=k,
            t=seg.t[::k].tolist(),
            pos=seg.pos[::k].tolist(),
            end=seg.pos[-1].tolist() if len(seg.pos) else [0.0, 0.0, 0.0],
        )
        self.emit("seg", msg)
