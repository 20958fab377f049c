"""The control socket's commands: one handler each, in a table.

A request is a JSON object ``{"cmd": NAME, ...}``; the reply is a JSON object with
``ok`` (the request was understood and done) and either the command's fields or
``error`` (why not). ``HANDLERS`` maps each command to a function
``(daemon, request) -> reply``; ``handle(daemon, frames)`` parses and dispatches
and always answers: a request of more than one frame, over ``MAX_REQUEST`` bytes,
not UTF-8, not JSON (NaN and Infinity are not JSON), nested too deeply or not an
object is refused with the reason, and a handler that fails is an error reply (logged
with its traceback), never the daemon's end. The socket itself drops a message over
``MAX_MESSAGE`` bytes (ZMQ_MAXMSGSIZE: the sender is disconnected, nothing is read).
"""

from __future__ import annotations

import json
import logging
import math
from collections.abc import Callable

from ins.knownpoints import DEFAULT_SIGMA
from ins.marks import Mark

Handler = Callable[[object, dict], dict]
log = logging.getLogger("insd")

MAX_REQUEST = 4096  # bytes; the longest real request (a known point with coordinates) ~200
MAX_MESSAGE = 1 << 20  # bytes; the REP socket disconnects a sender of more, unread


def _error(msg: str) -> dict:
    return {"ok": False, "error": msg}


def _is_number(v) -> bool:
    """A finite JSON number (not a bool, a string or null)."""
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def status(d, req: dict) -> dict:
    return {"ok": True, **d.status_dict()}


def mark(d, req: dict) -> dict:
    """``{"cmd": "mark", "kind": "stop"|"go", "t": board time s (optional: now)}``.

    ``t`` absent (or null) is now; else a finite number of seconds on the board's
    timebase, from the survey's first sample to at most ``pipeline.MARK_AHEAD_S`` after
    its last. A malformed request is an error; a mark the survey refuses (out of that
    range, two stops, ...) is ``accepted: false`` with the ``reason``, recorded and
    published as a rejected event; neither changes the survey."""
    kind = req.get("kind")
    if kind not in tuple(Mark):
        shown = repr(kind) if len(repr(kind)) <= 40 else repr(kind)[:40] + "..."
        return _error(f"mark kind {shown}: expected 'stop' or 'go'")
    t = req.get("t")
    if t is not None and not _is_number(t):
        shown = repr(t) if len(repr(t)) <= 40 else repr(t)[:40] + "..."
        return _error(f"mark t {shown}: a board time in s (a finite number), or none for now")
    if t is None:
        t = d.board_time_now()
    if t is None or d.pipeline is None:
        return _error("no samples yet: nothing to mark against")
    ok, reason = d.pipeline.software_mark(kind, float(t), "software")
    reply = {"ok": True, "accepted": ok, "kind": kind, "t": t, "survey": d.survey}
    if not ok:
        reply["reason"] = reason
    return reply


def new_survey(d, req: dict) -> dict:
    old = d.survey
    d.request_new_survey()
    return {"ok": True, "ended": old, "detail": "a new survey starts with the next frame"}


def relevel(d, req: dict) -> dict:
    if d.pipeline is None:
        return _error("no survey running")
    ok, detail = d.pipeline.relevel()
    return {"ok": ok, "detail": detail} if ok else _error(detail)


def known_point(d, req: dict) -> dict:
    """``{"cmd": "known-point", "name": "BM1"}`` (a point of the config's table) or
    with ``"r": [north, west, up]`` (m) and optional ``"sigma"`` (m)."""
    name = req.get("name")
    if not isinstance(name, str) or not name:
        return _error("known-point: give the point's name")
    if d.pipeline is None:
        return _error("no survey running")
    r, sigma = req.get("r"), req.get("sigma")
    if r is None:
        kp = d.known_points.get(name)
        if kp is None:
            have = ", ".join(sorted(d.known_points)) or "none: navigation.known_points"
            return _error(f"no known point {name!r} (have {have})")
        r = kp.r.tolist()
        if sigma is None:
            sigma = kp.sigma
    sigma = DEFAULT_SIGMA if sigma is None else sigma
    if not (
        isinstance(r, list | tuple)
        and len(r) == 3
        and all(map(_is_number, r))
        and max(map(abs, r)) <= 1e7
        and _is_number(sigma)
        and sigma > 0
    ):
        return _error(
            "known-point: r must be 3 numbers (north, west, up, m, within 10,000 "
            "km) and sigma a number > 0 (m)"
        )
    ok, detail = d.pipeline.known_point(name, [float(v) for v in r], float(sigma))
    return {"ok": True, "accepted": ok, "detail": detail, "survey": d.survey}


def same_as(d, req: dict) -> dict:
    """``{"cmd": "same-as", "stop": N}``: a loop closure, the trailer stands where it
    stood at stop N (1, 2, ...), its coordinates not known."""
    stop = req.get("stop")
    if not (isinstance(stop, int) and not isinstance(stop, bool) and 1 <= stop <= 10**9):
        shown = repr(stop) if len(repr(stop)) <= 40 else repr(stop)[:40] + "..."
        return _error(f"same-as: stop {shown}: the number of an earlier stop (1, 2, ...)")
    if d.pipeline is None:
        return _error("no survey running")
    ok, detail = d.pipeline.same_as(stop)
    return {"ok": True, "accepted": ok, "detail": detail, "survey": d.survey}


HANDLERS: dict[str, Handler] = {
    "status": status,
    "mark": mark,
    "new-survey": new_survey,
    "relevel": relevel,
    "known-point": known_point,
    "same-as": same_as,
}


def dispatch(d, req) -> dict:
    """The reply to a parsed request."""
    cmd = req.get("cmd") if isinstance(req, dict) else None
    handler = HANDLERS.get(cmd) if isinstance(cmd, str) else None
    if handler is None:
        shown = repr(cmd) if len(repr(cmd)) <= 40 else repr(cmd)[:40] + "..."
        return _error(f"unknown command {shown} ({', '.join(HANDLERS)})")
    return handler(d, req)


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def parse(frames) -> dict | str:
    """The request in ``frames`` (bytes, or the frames of one message) as a dict, or why
    it is refused."""
    if isinstance(frames, list | tuple):
        if len(frames) != 1:
            return f"a request is one message frame, not {len(frames)}"
        frames = frames[0]
    raw = bytes(frames)
    if len(raw) > MAX_REQUEST:
        return f"request too long: {len(raw)} bytes (at most {MAX_REQUEST})"
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        return f"not UTF-8 (byte {e.start})"
    try:
        req = json.loads(text, parse_constant=_no_constant)
    except RecursionError:
        return "not JSON: nested too deeply"
    except ValueError as e:
        return f"not JSON: {e}"
    if not isinstance(req, dict):
        return f'a request is a JSON object {{"cmd": ...}}, not {type(req).__name__}'
    return req


def handle(d, frames) -> dict:
    """The reply to a request (its bytes, or the frames of its message): always a dict,
    ``{"ok": false, "error": ...}`` for anything refused or failed."""
    req = parse(frames)
    if isinstance(req, str):
        return _error(req)
    try:
        return dispatch(d, req)
    except Exception as e:  # noqa: BLE001 - one request must never end the daemon
        log.exception("control request %.200r failed", req)
        return _error(f"internal error: {type(e).__name__}: {e}")


def encode(reply: dict) -> bytes:
    """A reply as JSON bytes; a value JSON has no word for (NaN, a numpy scalar) is sent
    as null or its text rather than failing the reply."""

    def clean(v):
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {str(k): clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    return json.dumps(clean(reply), default=str, allow_nan=False).encode()
