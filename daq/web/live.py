"""The survey so far, as the page draws it, and the live updates to every open page.

:class:`Live` is fed the daemon's stream messages (``on_message(topic, msg)``, dicts as
``daq.payloads`` defines them) and, ``update_hz`` times a second, ``tick()``. It keeps:

- the track: points ``[t, east, north, up, valid, segment]`` (t board time s; east,
  north, up m from the start point on the plan's axes: true north through
  ``daq.outputs.geodesy.plan_axes`` with the origin's declination, else magnetic), one kept
  each ``KEEP_M`` of horizontal travel (or ``KEEP_UP_M`` of height, or a change of
  segment or validity). At each stop the corrected segment (``seg``) replaces the
  real-time points over its time span, and the stay after it is held at its corrected
  end, as ``daq.post.trajectory`` does for the exports;
- the stops (index -> ``[t, east, north, up]``), the latest position with its 1-sigma,
  the phase and how long it has lasted (board s), the latest status, the recent events.

Every page gets, over server-sent events: ``snapshot`` (all of the above) when it
connects, then ``pos`` and ``track`` (new points; or, after a stop, the points from a
time on replaced) at ``update_hz``, ``event`` and ``status`` as they come, ``link``
when the daemon falls silent or speaks again. Each page has a bounded queue: a page
that does not read (a phone in a pocket on a bad link) loses updates and is sent a
fresh snapshot when it reads again; nobody else waits for it.
"""

from __future__ import annotations

import asyncio
import json
import math
import time
from bisect import bisect_left
from collections import deque

import numpy as np

from daq.outputs.geodesy import plan_axes
from daq.web.config import WebSetup

KEEP_M = 0.25  # m of horizontal travel between kept points
KEEP_UP_M = 0.05  # m of height between kept points
QUEUE = 256  # updates queued per page before it is counted as lagging
SILENT_S = 3.0  # s without a message from the daemon: the link is "silent"
EVENTS_KEPT = 100
#: event kinds the crew must see as problems (besides rejected marks and a lost device)
PROBLEM_KINDS = ("problem", "gap", "overflow")


def sse(name: str, data) -> bytes:
    """One server-sent event, encoded."""
    return f"event: {name}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n".encode()


def _r(v, nd: int = 3):
    return None if v is None or not math.isfinite(v) else round(float(v), nd)


def is_problem(ev: dict) -> bool:
    """Whether an event is one the crew should see as a problem."""
    kind = ev.get("kind", "")
    if kind in PROBLEM_KINDS or not ev.get("accepted", True):
        return True
    return kind == "device" and ev.get("detail", "").endswith("lost")


class Client:
    """One open page's queue of encoded updates."""

    def __init__(self):
        self.queue: asyncio.Queue[bytes] = asyncio.Queue(QUEUE)
        self.lagged = False
        self.dropped = 0

    def put(self, item: bytes) -> None:
        try:
            self.queue.put_nowait(item)
        except asyncio.QueueFull:
            self.lagged = True
            self.dropped += 1

    def drain(self) -> None:
        while not self.queue.empty():
            self.queue.get_nowait()


class Live:
    """The survey so far and the open pages (see module doc). Not thread-safe: one
    event loop feeds and reads it."""

    def __init__(self, setup: WebSetup, clock=time.monotonic):
        self.setup = setup
        self.clock = clock
        self.clients: set[Client] = set()
        self.events: deque[dict] = deque(maxlen=EVENTS_KEPT)
        self.status: dict | None = None
        self.messages = 0
        self._last_message = -math.inf
        self.link = "waiting"  # waiting | ok | silent
        self._reset("")

    def _reset(self, survey: str) -> None:
        self.survey = survey
        self.points: list[list] = []
        self._ts: list[float] = []
        self.stops: dict[int, list] = {}
        self.pos: dict | None = None
        self._new_from = 0  # points not yet sent to the pages start here
        self._replace_from: float | None = None  # a time from which the pages replace
        self._held: tuple[int, list] | None = None  # (segment, end) of the latest stop
        self._phase: str | None = None
        self._phase_t0 = 0.0
        self._pos_dirty = False
        self._stops_dirty = False

    # -- the plan's axes -------------------------------------------------------------
    def plan(self, xyz) -> np.ndarray:
        """(n, 3) east, north, up (m) of fixed-frame positions (m)."""
        p = np.asarray(xyz, float).reshape(-1, 3)
        e, n = plan_axes(p, self.setup.declination if self.setup.true_north else 0.0)
        return np.column_stack([e, n, p[:, 2]])

    # -- the stream ------------------------------------------------------------------
    def on_message(self, topic: str, m: dict) -> None:
        self.messages += 1
        self._last_message = self.clock()
        if self.link != "ok":
            self.link = "ok"
            self.broadcast("link", {"state": "ok"})
        if topic == "pos":
            self._on_pos(m)
        elif topic == "seg":
            self._on_seg(m)
        elif topic == "event":
            self._on_event(m)
        elif topic == "status":
            self.status = m
            self.broadcast("status", self._status())

    def _new_survey(self, survey: str) -> None:
        self._reset(survey)
        self.broadcast_snapshot()

    def _on_pos(self, m: dict) -> None:
        if m.get("survey") != self.survey:
            self._new_survey(m.get("survey", ""))
        t, seg, valid, phase = m["t"], int(m["segment"]), bool(m["valid"]), m["phase"]
        e, n, u = self.plan([m["x"], m["y"], m["z"]])[0].tolist()
        if phase != self._phase:
            self._phase, self._phase_t0 = phase, t
        self.pos = {
            "survey": self.survey,
            "t": _r(t, 2),
            "utc": m.get("utc"),
            "e": _r(e),
            "n": _r(n),
            "u": _r(u),
            "x": _r(m["x"]),
            "y": _r(m["y"]),
            "z": _r(m["z"]),
            "sigma_h": _r(m.get("sigma_h")),
            "sigma_v": _r(m.get("sigma_v")),
            "phase": phase,
            "phase_s": _r(t - self._phase_t0, 1),
            "segment": seg,
            "valid": valid,
            "heading": None if m.get("heading") is None else _r(m["heading"], 1) % 360.0,
            "speed": _r(math.hypot(m.get("vx", 0.0), m.get("vy", 0.0)), 2),
            "lat": m.get("lat"),
            "lon": m.get("lon"),
            "h": _r(m.get("h")),
        }
        self._pos_dirty = True
        if self._held is not None and seg == self._held[0]:
            e, n, u = self._held[1]  # the stay after a stop: at its corrected end
        self._keep([t, _r(e), _r(n), _r(u), int(valid), seg])

    def _keep(self, p: list) -> None:
        if self.points:
            q = self.points[-1]
            if p[0] <= q[0]:
                return
            if (
                p[4] == q[4]
                and p[5] == q[5]
                and math.hypot(p[1] - q[1], p[2] - q[2]) < KEEP_M
                and abs(p[3] - q[3]) < KEEP_UP_M
            ):
                return
        self.points.append(p)
        self._ts.append(p[0])

    def _on_seg(self, m: dict) -> None:
        if m.get("survey") != self.survey:
            return
        t = m.get("t") or []
        if not t:
            return
        index = int(m["index"])
        enu = self.plan(m["pos"])
        end = self.plan(m["end"])[0]
        end_r = [_r(v) for v in end.tolist()]
        t0, t1 = float(t[0]), float(t[-1])
        i0 = bisect_left(self._ts, t0 - 1e-9)
        i1 = bisect_left(self._ts, t1 + 1e-9)
        tail = self.points[i1:]
        valid = int(m.get("valid", True))
        del self.points[i0:], self._ts[i0:]
        for k, tk in enumerate(t):
            e, n, u = enu[k].tolist()
            self._keep([float(tk), _r(e), _r(n), _r(u), valid, index])
        for p in tail:
            if p[5] == index:
                p = [p[0], *end_r, p[4], p[5]]
            self._keep(p)
        self.stops[index] = [_r(float(m["t_stop"]), 2), *end_r]
        self._stops_dirty = True
        if self._held is None or index >= self._held[0]:
            self._held = (index, end_r)
        self._replace_from = t0 if self._replace_from is None else min(self._replace_from, t0)
        self._new_from = min(self._new_from, i0)

    def _on_event(self, m: dict) -> None:
        ev = {
            "kind": m.get("kind", ""),
            "t": _r(m.get("t"), 2),
            "source": m.get("source", ""),
            "accepted": bool(m.get("accepted", True)),
            "detail": m.get("detail", ""),
            "survey": m.get("survey", ""),
            "at": time.time(),
        }
        ev["problem"] = is_problem(ev)
        self.events.append(ev)
        if ev["kind"] == "survey-start" and ev["survey"] != self.survey:
            self._new_survey(ev["survey"])
        self.broadcast("event", ev)

    def _status(self) -> dict:
        s = dict(self.status or {})
        s.pop("schema", None)
        s["drops"] = int(s.get("ring_overflows", 0)) + int(s.get("lost_frames", 0))
        s["link"] = self.link
        return s

    # -- the pages ---------------------------------------------------------------------
    def tick(self) -> None:
        """Send what changed since the last tick (call ``update_hz`` times a second)."""
        if self.link == "ok" and self.clock() - self._last_message > SILENT_S:
            self.link = "silent"
            self.broadcast("link", {"state": "silent"})
        if self._replace_from is not None or self._new_from < len(self.points):
            self.broadcast(
                "track",
                {
                    "survey": self.survey,
                    "from_t": self._replace_from,
                    "points": self.points[self._new_from :],
                },
            )
            self._replace_from = None
            self._new_from = len(self.points)
        if self._pos_dirty and self.pos is not None:
            self._pos_dirty = False
            self.broadcast("pos", self.pos)
        if self._stops_dirty:
            self._stops_dirty = False
            self.broadcast("stops", self._stops())

    def _stops(self) -> list:
        return [[i, *v] for i, v in sorted(self.stops.items())]

    def snapshot(self) -> dict:
        """Everything a page draws, at once."""
        s = self.setup
        return {
            "survey": self.survey,
            "points": self.points,
            "stops": self._stops(),
            "pos": self.pos,
            "status": self._status() if self.status else None,
            "link": self.link,
            "events": list(self.events),
            "setup": {
                "true_north": s.true_north,
                "declination": s.declination,
                "origin": s.origin,
                "known_points": self._known_points(),
                "strategy": s.strategy,
                "takes_known_points": s.takes_known_points,
                "source": s.source,
                "rate_hz": s.rate_hz,
                "version": s.version,
                "update_hz": s.web.update_hz,
            },
        }

    def _known_points(self) -> list[dict]:
        out = []
        for name, p in sorted(self.setup.known_points.items()):
            e, n, u = self.plan([p["north"], p["west"], p["up"]])[0].tolist()
            out.append({"name": name, "e": _r(e), "n": _r(n), "u": _r(u), **p})
        return out

    def add_client(self) -> Client | None:
        """A new page's queue, its snapshot first; None when ``max_clients`` are open."""
        if len(self.clients) >= self.setup.web.max_clients:
            return None
        c = Client()
        c.put(sse("snapshot", self.snapshot()))
        self.clients.add(c)
        return c

    def remove_client(self, c: Client) -> None:
        self.clients.discard(c)

    def broadcast(self, name: str, data) -> None:
        if not self.clients:
            return
        item = sse(name, data)
        for c in self.clients:
            c.put(item)

    def broadcast_snapshot(self) -> None:
        if self.clients:
            item = sse("snapshot", self.snapshot())
            for c in self.clients:
                c.drain()
                c.put(item)
        self._new_from = len(self.points)
        self._replace_from = None

    def resync(self, c: Client) -> None:
        """A page that lagged: its queue emptied, a fresh snapshot queued."""
        c.drain()
        c.lagged = False
        c.put(sse("snapshot", self.snapshot()))
