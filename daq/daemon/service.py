"""``insd run``: the acquisition thread, the navigator loop, the stream, control, recording.

Threads:

- *acquisition*: ``source.read`` -> :class:`daq.daemon.ring.FrameRing` -> a zero-byte ping
  on an inproc socket. It never waits on anything downstream; a full ring drops
  (and counts) frames. It (re)opens the device with exponential backoff.
- *main* (the navigator loop): waits on the control socket and the ping, drains
  the ring into the survey's :class:`daq.daemon.pipeline.Pipeline` (recorder, navigator,
  publisher), answers control requests, sends status once a second, feeds the
  systemd watchdog while both threads make progress.
- *gpio* (only with ``[button] source = "gpio"``): edge events -> marks.

NMEA (``[nmea]``, on by default when the origin has a longitude) is served from the
main loop too: the pipeline hands each block of states to a :class:`daq.outputs.nmea.NmeaFeed`,
which picks 1..10 fixes a second on the samples' UTC and writes them to its
non-blocking TCP clients (and pty). Every listening socket is bound before the device
is opened: a port in use stops the daemon at once with the field named.

SIGTERM / SIGINT stop the loop; the recording is closed and fsynced, the sockets
closed, within well under 2 s.
"""

from __future__ import annotations

import errno
import gc
import logging
import math
import os
import queue
import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import zmq

from daq import __version__, security
from daq.config import DaemonConfig
from daq.daemon import control, realtime
from daq.daemon.acquisition import Acquisition
from daq.daemon.pipeline import Pipeline
from daq.daemon.publisher import Publisher, ipc_endpoint
from daq.daemon.ring import FrameRing
from daq.daemon.sdnotify import Notifier
from daq.payloads import EventMsg, StatusMsg
from daq.record.recorder import Recorder, RecordingLock, RecordingLocked, free_mb, survey_id
from hal.button import DinButton
from hal.calibration import Calibration
from hal.clocksync import ClockSync
from hal.source import make_source

log = logging.getLogger("insd")
VERSION = __version__


def open_fake(cfg):
    """The fake board's source (hal's, lap after lap) and its lap length in samples."""
    from daq.daemon.lapsource import LapSource

    src = LapSource(cfg)
    return src, src.lap_samples


class Daemon:
    """Wires source, ring, pipeline, publisher, recorder and control (see module doc)."""

    def __init__(self, cfg: DaemonConfig, status_line: bool | None = None):
        self.cfg = cfg
        self.rate = float(cfg.source.rate_hz)
        self.calibration = Calibration(cfg.calibration_config())
        self.known_points = cfg.known_points_table()
        self.notifier = Notifier()
        if status_line is None:
            mode = cfg.daemon.status_line
            status_line = mode == "on" or (
                mode == "auto"
                and sys.stderr.isatty()
                and not self.notifier.enabled
                and "INVOCATION_ID" not in os.environ
            )
        self.status_line = status_line
        self._stop = False
        self.started = time.monotonic()
        self.pipeline: Pipeline | None = None
        self.recorder: Recorder | None = None
        self.survey = ""
        self.lap = 0
        self.lap_samples: int | None = None
        self.surveys: list[str] = []
        self.device = "opening"
        self.clock = ClockSync(self.rate)
        self._frames_seen = 0
        self._last_counter: int | None = None
        self._last_host = 0.0
        self._gpio_marks: queue.SimpleQueue = queue.SimpleQueue()
        self._new_survey_requested = False
        self._button_state: dict | None = None  # the board button's, at the last survey's end
        self.nmea = None  # daq.outputs.nmea.NmeaFeed while serving NMEA
        self.gnss = None  # hal.gnss.gpsd.GnssThread while a GNSS source is configured
        self._gnss_state = ""  # the source's state last reported
        self._gnss_own = False  # gpsd reads insd's own NMEA: said once
        self.web = None  # daq.web.launcher.WebLauncher while serving the page
        self._resets: deque = deque()  # board restarts whose first frame is yet to come
        self._device_error = ""  # the last reason logged for the device not delivering
        self.lock: RecordingLock | None = None  # the recording directory's, while held
        self.disk_free_mb: float | None = None  # on the recording's filesystem, MB
        self.recording_error = ""  # why this survey is not (or no longer) recorded
        self._disk_low = False  # the low-space warning given, not yet cleared

    # ------------------------------------------------------------------ surveys
    def _start_survey(self, first_counter: int | None) -> None:
        lap = None
        if self.lap_samples and self.cfg.daemon.lap_surveys:
            lap = self.lap + 1
        sid = survey_id(lap=lap)
        utc_offset = time.time() - time.monotonic()
        seq = self.pub.seq
        rec = None
        din = self.cfg.button.source == "din"
        # the toggle's state carries on from the survey before (its next press means the
        # same across `insd survey new`); recorded, so the replay's button starts alike
        button = DinButton(self.cfg.button, self._button_state) if din else None
        if self.cfg.recording.enabled:
            meta = {
                "survey": sid,
                "insd": VERSION,
                "started_utc": time.time(),
                "utc_offset": utc_offset,
                "rate_hz": self.rate,
                "nch": self.cfg.source.nch,
                "seq_start": dict(seq),
                "lap": lap,
                "lap_samples": self.lap_samples,
                "first_counter": first_counter,
                "source": self.cfg.source.kind,
                "complete": False,
            }
            if button is not None and self._button_state is not None:
                meta["button"] = button.state()
            snapshot = {
                "daemon": self.cfg.snapshot(),
                "calibration": self.calibration.config.model_dump(mode="json"),
            }
            root = self.cfg.recording.root()
            why = self._no_room(root) or self._take_lock(root)
            if not why:
                try:
                    # the recorder makes the directory unique (a restart in the same
                    # second, a clock set back): its name is the survey's id, in every
                    # message too
                    rec = Recorder(root / sid, meta, snapshot, self.cfg.recording.fsync_interval)
                    sid = rec.survey
                except OSError as e:  # a full card must not stop the positions
                    why = f"not recorded: {root}: {os.strerror(e.errno) if e.errno else e}"
            self.recording_error = why
        while sid in self.surveys:  # not recorded: unique within this run
            sid = survey_id(lap=lap) + f"-{len(self.surveys)}"
        self.survey = sid
        self.surveys.append(sid)
        self.recorder = rec
        self.pipeline = Pipeline(
            self.cfg.navigation.nav_config(),
            self.calibration,
            sid,
            self.pub.send,
            seq,
            rate_hz=self.rate,
            pos_rate_hz=self.cfg.stream.pos_rate_hz,
            button=button,
            utc_offset=utc_offset,
            recorder=rec,
            observers=[self.nmea] if self.nmea else [],
            gnss=self.cfg.gnss,
        )
        self._event("survey-start", detail=str(rec.dir) if rec else "not recorded")
        log.info("survey %s started%s", sid, f", recording to {rec.dir}" if rec else "")
        if self.recording_error:
            log.error("survey %s: %s", sid, self.recording_error)
            self._event("recording", accepted=False, detail=self.recording_error)

    # ------------------------------------------------------------------ the disk
    def _take_lock(self, root) -> str:
        """The recording directory's lock, if the start could not take it for space;
        why not ('' once held)."""
        if self.lock is None or self.lock.held:
            return ""
        try:
            self.lock.acquire()
        except RecordingLocked as e:  # another insd took the directory meanwhile
            return f"not recorded: {e}"
        except OSError as e:
            return f"not recorded: {root}: {e.strerror or e}"
        return ""

    def _no_room(self, root) -> str:
        """Why a survey cannot be recorded for space ('' if it can)."""
        self.disk_free_mb = free = free_mb(root)
        reserve = self.cfg.recording.reserve_free_mb
        if free is not None and free < reserve:
            return (
                f"not recorded: {free:.1f} MB free on {root}, under "
                f"recording.reserve_free_mb ({reserve:g} MB)"
            )
        return ""

    def _watch_disk(self) -> None:
        """Once a second: the free space, a warning under ``warn_free_mb``, the recording
        stopped (cleanly, replayable) under ``reserve_free_mb`` or when a write failed;
        navigating and publishing go on. Space back: the next survey is recorded."""
        rc = self.cfg.recording
        if not rc.enabled:
            return
        root = rc.root()
        self.disk_free_mb = free = free_mb(root)
        rec = self.recorder
        if rec is not None and rec.error:
            self._stop_recording(
                f"recording stopped: {rec.error} ({rec.dir}); what was "
                "written before stays replayable",
                close=False,
            )
        elif rec is not None and free is not None and free < rc.reserve_free_mb:
            self._stop_recording(
                f"recording stopped: {free:.1f} MB free, under "
                f"recording.reserve_free_mb ({rc.reserve_free_mb:g} MB); "
                f"{rec.dir} is closed and replayable",
                close=True,
            )
        if free is None:
            return
        if free < rc.warn_free_mb and not self._disk_low:
            self._disk_low = True
            self._event(
                "recording",
                accepted=False,
                detail=(
                    f"disk low: {free:.0f} MB free on {root} (recording.warn_free_mb "
                    f"{rc.warn_free_mb:g} MB); recording stops under {rc.reserve_free_mb:g} MB"
                ),
            )
        elif free >= rc.warn_free_mb and self._disk_low:
            self._disk_low = False
            back = self.recorder is None and self.recording_error
            self._event(
                "recording",
                detail=f"{free:.0f} MB free on {root}"
                + (
                    ": space is back; the next survey is recorded (insd survey new starts one now)"
                    if back
                    else ""
                ),
            )

    def _stop_recording(self, why: str, close: bool) -> None:
        rec, p = self.recorder, self.pipeline
        log.error("survey %s: %s", self.survey, why)
        self._event("recording", accepted=False, detail=why)  # into the recording, if it can
        if close and p is not None:
            rec.close(
                stopped=why,
                marks=p.marks,
                marks_rejected=p.marks_rejected,
                segments=p.segments,
                gaps=p.gaps,
            )
        self.recorder = None
        if p is not None:
            p.recorder = None
        self.recording_error = why

    def _end_survey(self) -> None:
        p = self.pipeline
        if p is None:
            return
        self._event("survey-end", detail=f"{p.position} samples, {p.segments} segments")
        if self.recorder is not None:
            self.recorder.close(
                marks=p.marks, marks_rejected=p.marks_rejected, segments=p.segments, gaps=p.gaps
            )
            log.info(
                "survey %s closed: %d samples, %d segments, %d marks",
                self.survey,
                p.position,
                p.segments,
                p.marks,
            )
        if p.button is not None:
            self._button_state = p.button.state()
        self.pipeline = None
        self.recorder = None

    def _event(
        self,
        kind: str,
        t: float | None = None,
        source: str = "daemon",
        accepted: bool = True,
        detail: str = "",
    ) -> None:
        seq = self.pub.next_seq("event")
        self.pub.send(
            "event",
            EventMsg(
                seq=seq,
                survey=self.survey,
                kind=kind,
                t=t,
                source=source,
                accepted=accepted,
                detail=detail,
            ),
        )
        if kind not in ("survey-start", "survey-end") and self.recorder is not None:
            self.recorder.event(kind=kind, t=t, detail=detail)

    # ------------------------------------------------------------------ frames
    def _drain(self) -> int:
        n = 0
        while True:
            blk = self.ring.read()
            if len(blk) == 0:
                break
            n += len(blk)
            if self.ring.take_overflow():
                self._event(
                    "overflow",
                    float(blk.counter[0]) / self.rate,
                    detail=f"{self.ring.overflows} frames lost in total (ring full)",
                )
            last_counter, last_host = int(blk.counter[-1]), float(blk.host_time[-1])
            self._feed_restarts(blk)
            # after the feed: the clock's fit (twice a second, 0.3 ms) is for marks and
            # GPIO edges, which come later in the loop, not for the positions waiting
            self._last_counter, self._last_host = last_counter, last_host
            self.clock.update(last_counter, last_host)
        self._frames_seen += n
        return n

    def _feed_restarts(self, blk) -> None:
        """Feed ``blk``, each board restart applied just before its first new frame (or
        the first after it, had the ring dropped that one)."""
        q = self.acq.resets
        while not q.empty():
            self._resets.append(q.get())
        while self._resets and len(blk) and int(blk.counter[-1]) >= self._resets[0].counter:
            r = self._resets.popleft()
            k = int(np.searchsorted(blk.counter, r.counter))
            if k:
                self._feed(blk[:k])
            self._board_restart(r)
            blk = blk[k:]
        if len(blk):
            self._feed(blk)

    def _board_restart(self, r) -> None:
        """A confirmed board restart (hal.health.CounterReset): an event, and the downtime a
        gap: positions invalid until the next stop (the trailer may have moved meanwhile)."""
        detail = (
            f"board restarted: its counter went from {r.last} back to {r.raw}; "
            f"{r.gap} samples ({r.gap / self.rate:.2f} s) down, kept as a gap"
        )
        log.warning("%s", detail)
        self._event("board-restart", r.counter / self.rate, detail=detail)
        if self.pipeline is not None:
            self.pipeline.device_gap(detail + "; invalid until the next stop")

    def _feed(self, blk) -> None:
        n = self.lap_samples
        laps = self.cfg.daemon.laps
        while len(blk):
            if n:
                lap_now = int(blk.counter[0]) // n
                if lap_now != self.lap:  # the fake board began another lap
                    self.lap = lap_now
                    if laps and self.lap >= laps:
                        log.info("%d lap(s) done", self.lap)
                        self._end_survey()
                        self._stop = True
                        return
                    if self.cfg.daemon.lap_surveys:
                        self._end_survey()
            if self._new_survey_requested:
                self._new_survey_requested = False
                self._end_survey()
            if self.pipeline is None:
                if self._stop:
                    return  # shutting down: frames after the last lap belong to no survey
                self._start_survey(int(blk.counter[0]))
            if not n:
                self.pipeline.feed(blk)
                return
            k = int(np.searchsorted(blk.counter, (self.lap + 1) * n))
            self.pipeline.feed(blk[:k])
            blk = blk[k:]

    def board_time_now(self) -> float | None:
        """The board's time now (s, sample timebase), from the clock fit; None before
        any frame."""
        now = time.monotonic()
        if self.clock.ready:
            return float(self.clock.host_to_counter(now)) / self.rate
        if self._last_counter is None:
            return None
        return self._last_counter / self.rate + (now - self._last_host)

    # ------------------------------------------------------------------ status
    def status_dict(self) -> dict:
        h = self.source.health()
        p = self.pipeline
        st = p.state if p else {"phase": "-", "segment": 0, "valid": True, "pos": [0.0] * 3}
        return {
            "survey": self.survey,
            "uptime": time.monotonic() - self.started,
            "device": self.device,
            "sample_rate": self._rate_measured,
            "frames": h.get("frames", 0),
            "crc_errors": h.get("crc_errors", 0),
            "invalid_bytes": h.get("invalid_bytes", 0),
            "gaps": h.get("counter_gaps", 0),
            "lost_frames": h.get("lost_frames", 0),
            "reconnects": h.get("reconnects", 0),
            "ring_fill": self.ring.fill,
            "ring_overflows": self.ring.overflows,
            "pub_drops": self.pub.drops,
            "phase": st["phase"],
            "segment": st["segment"],
            "valid": st["valid"],
            "position": st["pos"],
            "marks": p.marks if p else 0,
            "marks_rejected": p.marks_rejected if p else 0,
            "recording": str(self.recorder.dir) if self.recorder else None,
            "recording_error": self.recording_error,
            "disk_free_mb": self.disk_free_mb,
            "unconfirmed_frames": h.get("unconfirmed_frames", 0),
            "din_mismatch": h.get("din_mismatch", 0),
            "counter_resets": h.get("counter_resets", 0),
            "reset_gap_frames": h.get("reset_gap_frames", 0),
            "device_error": self.device_error(),
            "gnss": self.gnss_status(),
        }

    def device_error(self) -> str:
        """Why the device is not delivering ("" while it is): the source's latest failed
        open or reopen, or the read that lost it."""
        return getattr(self.source, "last_error", "") or self.acq.open_error

    def _device_state(self, now: float) -> str:
        acq = self.acq
        if not acq.is_open:
            return "lost" if acq.open_error and self._frames_seen else "opening"
        quiet = now - acq.last_frame_at
        if quiet < 0.1:
            return "streaming"
        h = self.source.health()
        if h.get("read_errors", 0) > h.get("reconnects", 0) or acq.open_error:
            return "lost"
        if quiet < 0.5:
            return self.device if self.device != "opening" else "streaming"
        return "silent" if acq.frames else "opening"

    def _status(self, now: float, dt: float) -> None:
        d = self.status_dict()
        seq = self.pub.next_seq("status")
        self.pub.send("status", StatusMsg(seq=seq, **d))
        x, y, z = d["position"]
        err = d["device_error"]
        text = (
            f"{d['phase']:>7} seg {d['segment']:>3}  N {x:9.3f}  W {y:9.3f}  Z {z:7.3f}"
            f"{'' if d['valid'] else ' INVALID'}  {d['sample_rate']:5.0f} Hz  "
            f"{d['device']}{': ' + err if err else ''}  "
            f"drops {d['ring_overflows'] + d['lost_frames']}"
        )
        self.notifier.status(text)
        if self.status_line:
            sys.stderr.write("\r\x1b[K" + text)
            sys.stderr.flush()
        elif now - self._last_log >= 10.0:
            self._last_log = now
            log.info("%s", text)

    # ------------------------------------------------------------------ main
    def request_stop(self, *_args) -> None:
        self._stop = True

    def request_new_survey(self) -> None:
        """Close this survey and start the next with the next frame."""
        self._new_survey_requested = True

    def run(self) -> int:
        """Run until SIGTERM / SIGINT (or the fake board's laps are done): 0; 2 if another
        daemon holds the recording directory or it cannot be used; 1 if a socket cannot
        be bound."""
        if self.cfg.recording.enabled:
            root = self.cfg.recording.root()
            self.lock = RecordingLock(root)
            try:
                self.lock.acquire()
            except RecordingLocked as e:
                log.error("%s", e)
                return 2
            except OSError as e:
                if e.errno not in (errno.ENOSPC, errno.EDQUOT):
                    log.error("recording.directory: cannot use %s: %s", root, e.strerror or e)
                    return 2
                # a full card: the positions first; the lock is taken when space is back
                log.error(
                    "recording.directory: %s: %s: running without recording", root, e.strerror
                )
        try:
            return self._run()
        finally:
            if self.lock is not None:
                self.lock.release()

    def _run(self) -> int:
        cfg = self.cfg
        self._scheduling()  # before any thread starts: they inherit it
        from ins import kernels

        slow = [m for m, ok in kernels.compiled().items() if not ok]
        if slow:
            log.warning(
                "the navigation loops run uncompiled (%s): correct but slow, the "
                "smoother cannot keep up with 500 Hz; reinstall with a C compiler "
                "at hand",
                ", ".join(slow),
            )
        if cfg.nmea.enabled is None and not cfg.nmea_active:
            log.warning(
                "no NMEA: the start point has no longitude (set [navigation.origin] "
                "latitude and longitude, or [nmea] enabled = false)"
            )
        if cfg.nmea_active:
            from daq.daemon.nmeaserver import NmeaError, NmeaFeed, NmeaServer

            try:
                server = NmeaServer.from_config(cfg.nmea).bind()
            except NmeaError as e:
                log.error("%s", e)
                return 1
            self.nmea = NmeaFeed(cfg.nmea, cfg.navigation.origin, server)
        web_blocked = cfg.web.enabled and cfg.web_blocked()
        if web_blocked:
            log.warning("no web page: %s", web_blocked)
        elif cfg.web.enabled:
            from daq.web.launcher import WebError, WebLauncher

            try:
                self.web = WebLauncher(cfg, self.known_points, VERSION).bind()
            except WebError as e:
                log.error("%s", e)
                if self.nmea is not None:
                    self.nmea.server.close()
                return 1
        self.ctx = zmq.Context()
        if cfg.source.kind == "fake":
            self.source, self.lap_samples = open_fake(cfg.source)
        else:
            self.source = make_source(cfg.source)
        if cfg.button.source == "gpio":
            self._start_gpio()
        cap = int(math.ceil(cfg.daemon.ring_seconds * self.rate))
        self.ring = FrameRing(cap, cfg.source.nch, out_capacity=max(4096, cap // 8))
        endpoints = list(cfg.stream.endpoints)
        ipc = ipc_endpoint() if cfg.stream.ipc else None
        if ipc:
            endpoints.append(ipc)
        try:
            keys, self._auth = self._security()
            self.pub = Publisher(endpoints, cfg.stream.sndhwm, self.ctx, curve=keys)
            rep = self.ctx.socket(zmq.REP)
            rep.setsockopt(zmq.LINGER, 0)
            rep.setsockopt(zmq.MAXMSGSIZE, control.MAX_MESSAGE)  # a flood is never read
            if keys is not None and not security.is_local(cfg.control.endpoint):
                security.serve_curve(rep, keys)
            rep.bind(cfg.control.endpoint)
            gid = security.group_id(cfg.security.ipc_group)
            for e in (ipc, cfg.control.endpoint):
                if e:
                    security.restrict_ipc(e, gid)
        except (zmq.ZMQError, OSError, security.KeyFileError) as e:
            log.error("cannot bind the stream or control socket: %s", e)
            if self._auth is not None:
                self._auth.stop()
            self.ctx.destroy(0)
            if self.nmea is not None:
                self.nmea.server.close()
            if self.web is not None:
                self.web.close()
            return 1
        pull = self.ctx.socket(zmq.PULL)
        pull.bind("inproc://ring")
        self.acq = Acquisition(
            self.source,
            self.ring,
            self.ctx,
            cfg.daemon.reopen_backoff,
            cfg.daemon.read_frames,
            read_period=cfg.daemon.read_period_ms / 1000,
            publish_step=max(1, int(round(self.rate / cfg.stream.pos_rate_hz))),
            batch=cfg.daemon.batch_ms / 1000,
        )
        old = {s: signal.signal(s, self.request_stop) for s in (signal.SIGTERM, signal.SIGINT)}
        if self.web is not None:
            from daq.web.launcher import connect_endpoint

            self.web.start(connect_endpoint(self.pub.endpoints), cfg.control.endpoint)
        if cfg.gnss.source != "none":
            self._start_gnss()
        self.acq.start()
        poller = zmq.Poller()
        poller.register(rep, zmq.POLLIN)
        poller.register(pull, zmq.POLLIN)
        log.info(
            "insd %s: stream on %s, control on %s",
            VERSION,
            ", ".join(self.pub.endpoints),
            cfg.control.endpoint,
        )
        if self.nmea is not None:
            srv = self.nmea.server
            log.info(
                "NMEA %s on tcp://%s:%d%s",
                "+".join(cfg.nmea.sentences),
                *srv.address,
                f" and {srv.pty_path}" if srv.pty_path else "",
            )
        # the start-up's objects (modules, config, sockets: about 47,000) out of the
        # collector's sight: a full collection over them held the loop 25 ms mid-survey;
        # later ones see only what came after (the garbage collected first, not frozen)
        gc.collect()
        gc.freeze()
        self.notifier.ready("starting")
        wd = self.notifier.watchdog_interval
        last_wd = last_status = time.monotonic()
        self._last_log = -math.inf
        self._rate_measured = 0.0
        frames_at_status = 0
        hb_at_wd, loops = self.acq.heartbeat, 0
        # the acquisition thread pings when frames are due: the timeout is for a quiet
        # device, and longer than a read period so that it never races the next ping
        timeout_ms = 100
        try:
            while not self._stop:
                try:
                    events = dict(poller.poll(timeout_ms))
                except zmq.ZMQError:  # EINTR from a signal
                    continue
                loops += 1
                if pull in events:  # the pings (one or two): read without raising Again
                    while pull.get(zmq.EVENTS) & zmq.POLLIN:
                        pull.recv(zmq.NOBLOCK)
                if not self._drain() and self.nmea is not None:
                    self.nmea.server.poll()  # clients connect while the device is quiet
                self._apply_gpio()
                if self.gnss is not None:
                    self._apply_gnss()
                if rep in events:
                    try:
                        frames = rep.recv_multipart(zmq.NOBLOCK)  # all of it, so REP can reply
                    except zmq.Again:
                        frames = None
                    if frames is not None:
                        try:
                            rep.send(control.encode(control.handle(self, frames)))
                        except zmq.ZMQError:
                            pass  # the client went away
                now = time.monotonic()
                err = self.device_error()
                if err != self._device_error:  # once per change, not once a loop
                    if err:
                        log.warning("device: %s", err)
                    elif self._device_error:
                        log.info("device: delivering again")
                    self._device_error = err
                state = self._device_state(now)
                if state != self.device:
                    if state == "lost" or self.device == "lost":
                        log.warning("device %s -> %s", self.device, state)
                    self._event("device", detail=f"{self.device} -> {state}")
                    if state == "lost" and self.pipeline is not None:
                        self._drain()
                        self.pipeline.device_gap(f"device lost ({self.device} -> lost)")
                    self.device = state
                if self.recorder is not None:
                    self.recorder.tick(now)
                if now - last_status >= cfg.daemon.status_interval:
                    dt = now - last_status
                    self._rate_measured = (self._frames_seen - frames_at_status) / dt
                    frames_at_status, last_status = self._frames_seen, now
                    self._watch_disk()
                    self._status(now, dt)
                    if self.web is not None and not self._stop:
                        self.web.poll(now)
                if wd and now - last_wd >= wd:
                    if self.acq.heartbeat != hb_at_wd and self.acq.is_alive() and loops:
                        self.notifier.watchdog()
                    hb_at_wd, loops, last_wd = self.acq.heartbeat, 0, now
        finally:
            t0 = time.monotonic()
            self.notifier.stopping()
            if self.web is not None:
                self.web.stop()  # its shutdown overlaps the recording's close
            self.acq.stop.set()
            self.acq.join(1.0)
            if self.gnss is not None:
                self.gnss.stop()
            self._drain()
            self._end_survey()
            for s, h in old.items():
                signal.signal(s, h)
            if self.status_line:
                sys.stderr.write("\n")
            self.pub.close()
            rep.close(0)
            pull.close(0)
            if self._auth is not None:
                self._auth.stop()
            self.ctx.destroy(0)
            if self.nmea is not None:
                self.nmea.server.close()
            if self.web is not None:
                self.web.close()
            self.notifier.close()
            log.info("stopped in %.2f s", time.monotonic() - t0)
        return 0

    def _scheduling(self) -> None:
        """``[daemon] scheduling``: real time for every thread, or as started (the unit's
        CPUSchedulingPolicy=). Not permitted: a warning, and the survey goes on at the
        normal policy (its positions are the same; only their latency under load
        suffers)."""
        d = self.cfg.daemon
        if d.scheduling != "inherit":
            prio = d.priority or realtime.DEFAULT_PRIORITY
            try:
                realtime.apply(d.scheduling, prio)
            except PermissionError as e:
                log.warning(
                    "daemon.scheduling: cannot run %s at priority %d (%s): needs "
                    "CAP_SYS_NICE or an RLIMIT_RTPRIO of %d (LimitRTPRIO=), and "
                    "not RestrictRealtime=yes; under systemd set CPUSchedulingPolicy= "
                    "and CPUSchedulingPriority= in the unit instead. Running at %s: "
                    "the latency suffers when the machine is busy",
                    d.scheduling,
                    prio,
                    e.strerror or e,
                    prio,
                    realtime.describe(),
                )
                return
        where = "as started" if d.scheduling == "inherit" else "daemon.scheduling"
        if realtime.is_realtime():
            log.info("real-time scheduling: %s (%s)", realtime.describe(), where)

    # ------------------------------------------------------------------ security
    def _security(self):
        """The CURVE keypair for the sockets beyond loopback (None: none there, or
        insecure) and the authenticator that lets in only the listed clients."""
        sec, cfg = self.cfg.security, self.cfg
        self._auth = None
        wide = [
            e for e in [*cfg.stream.endpoints, cfg.control.endpoint] if not security.is_local(e)
        ]
        if not wide:
            return None, None
        if sec.insecure:
            log.warning(
                "serving %s WITHOUT CURVE (security.insecure = true): anyone who "
                "reaches it can read the stream%s",
                ", ".join(wide),
                " and send marks" if cfg.control.endpoint in wide else "",
            )
            return None, None
        keys = security.load_keypair(sec.secret_path())
        auth = None
        if sec.curve_clients:
            auth = security.start_authenticator(self.ctx, sec.curve_clients)
        log.info(
            "CURVE on %s (%s); the daemon's public key: %s",
            ", ".join(wide),
            f"clients of {sec.curve_clients}" if auth else "any client with the key",
            keys[0].decode(),
        )
        return keys, auth

    # ------------------------------------------------------------------ gpio
    def _start_gpio(self) -> None:
        from hal.button import GpioButton

        btn = GpioButton(self.cfg.button, self.clock)
        btn.open()

        def loop():
            while not self._stop:
                for m in btn.poll(0.1):
                    self._gpio_marks.put(m)
            btn.close()

        threading.Thread(target=loop, name="gpio", daemon=True).start()

    def _start_gnss(self) -> None:
        """The ``[gnss]`` source in its own thread; insd's own NMEA output (its pty,
        its TCP endpoint) named so that gpsd's reports of it are dropped."""
        from hal.gnss import open_gnss
        from hal.gnss.config import OwnDevices

        cfg = self.cfg
        own = OwnDevices()
        if self.nmea is not None:
            srv = self.nmea.server
            own = OwnDevices(srv.pty_path, srv.address)
        self.gnss = open_gnss(cfg.gnss, own, cfg.daemon.reopen_backoff)
        where = cfg.gnss.gpsd if cfg.gnss.source == "gpsd" else cfg.gnss.port
        log.info(
            "GNSS from %s %s%s",
            cfg.gnss.source,
            where,
            f", device {cfg.gnss.device}" if cfg.gnss.device else "",
        )

    def _apply_gnss(self) -> None:
        """The fixes that came since the last loop, to the survey at this position; the
        source's state changes as events."""
        g = self.gnss
        fixes = g.take()
        if self.pipeline is not None:
            for fix in fixes:
                self.pipeline.gnss_fix(fix)
        # an event when the link comes up and when it goes (or first fails), not at each
        # retry: the state flips between connecting and lost while gpsd is away
        up = "up" if g.state == "connected" else "down" if g.last_error else ""
        if up and up != self._gnss_state:
            self._event(
                "gnss",
                source="gnss",
                accepted=up == "up",
                detail="source connected"
                if up == "up"
                else f"source lost: {g.last_error} (retrying)",
            )
            self._gnss_state = up
        own = getattr(getattr(g, "reports", None), "own_seen", None)
        if own and not self._gnss_own:
            self._gnss_own = True
            detail = (
                f"gpsd reads insd's own NMEA ({', '.join(sorted(own))}): its reports "
                "are ignored (never fixes)"
            )
            log.warning("gnss: %s", detail)
            self._event("gnss", source="gnss", accepted=False, detail=detail)

    def gnss_status(self) -> dict | None:
        """The GNSS part of the status (None without a source): the source's state and
        latest report, the survey's fixes, their age and sigma."""
        g = self.gnss
        if g is None:
            return None
        p = self.pipeline
        out = p.gnss_status(time.time()) if p is not None else {}
        last = g.last or {}
        if "mode" not in out or last.get("at", -math.inf) > time.monotonic() - 2.0:
            # the receiver's latest report, fix or not (mode 1 in an outage)
            out.update({k: last[k] for k in ("mode", "satellites") if k in last})
            if last.get("status") is not None:
                out["status"] = last["status"]
        return {
            "source": self.cfg.gnss.source,
            "state": g.state,
            "error": g.last_error,
            "receiver": dict(g.stats),
            **out,
        }

    def _apply_gpio(self) -> None:
        while not self._gpio_marks.empty() and self.pipeline is not None:
            m = self._gpio_marks.get()
            t = m.counter / self.rate if m.counter is not None else self.board_time_now()
            if t is not None:
                self.pipeline.software_mark(m.kind, t, "gpio")


def default_state_hint(cfg: DaemonConfig) -> Path:
    return cfg.recording.root()
