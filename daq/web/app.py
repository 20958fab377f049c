"""The page's routes and its JSON API (a Starlette app; see ``docs/daemon.md``).

=================================  =========================================================
``GET /``                          the page (``static/index.html``; its JS and CSS under
                                   ``/static/``, all ours, nothing from the internet)
``GET /api/live``                  server-sent events: ``snapshot``, ``pos``, ``track``,
                                   ``stops``, ``event``, ``status``, ``link``
                                   (``daq.web.live``)
``GET /api/track``                 the survey so far: points, stops, latest position
``GET /api/status``                the daemon's status (the control socket's ``status``)
``POST /api/mark``                 ``{"kind": "stop"|"go"}``: the control socket's ``mark``
``POST /api/known-point``          ``{"name": "BM1"}``: its ``known-point``
``POST /api/same-as``              ``{"stop": 3}``: its ``same-as`` (a loop closure)
``POST /api/relevel``              its ``relevel``
``POST /api/new-survey``           its ``new-survey``
``GET /api/surveys``               the recorded surveys (``daq.web.surveys``)
``GET /api/surveys/{id}/export``   ``?format=geojson|gpx|kml|csv|parquet|arrow``: a
                                   download
=================================  =========================================================

The commands are passed to the daemon's control socket as they are (the body with its
``cmd``), so the validation and the replies are ``daq.daemon.control``'s, word for word: HTTP
200 with the reply when it is ``ok``, 400 with it when not, 503 when the daemon does not
answer. POST bodies must be JSON objects sent as ``application/json`` (which a page of
another site cannot send here without asking first), of at most ``MAX_BODY`` bytes: a
larger ``Content-Length`` is refused by the header, a chunked body read no further than
the limit, and either way the connection closes with the rest unread.

:class:`Guard` checks every request: with a token, it must come as ``?token=`` (the page
then sets a cookie and drops it from the address), the cookie, or ``Authorization:
Bearer``; on loopback without one, the ``Host`` must name this computer: 127.0.0.1,
``localhost``, ``[::1]`` or the address the page is bound to (so a page of another site
cannot reach it through a DNS name pointed at 127.0.0.1).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import secrets
from pathlib import Path
from urllib.parse import parse_qsl, urlencode

import zmq.asyncio
from starlette.applications import Starlette
from starlette.requests import ClientDisconnect, Request
from starlette.responses import FileResponse, JSONResponse, Response, StreamingResponse
from starlette.routing import Mount, Route
from starlette.staticfiles import StaticFiles

from daq.outputs.export import FORMATS
from daq.web import surveys
from daq.web.config import WebSetup
from daq.web.link import ControlLink, DaemonUnreachable, follow
from daq.web.live import Live

STATIC = Path(__file__).with_name("static")
COOKIE = "insd_token"
COOKIE_AGE_S = 30 * 24 * 3600
MAX_BODY = 4096
MAX_DEPTH = 8  # levels of a request's JSON (the page's are 1); the daemon gets no deeper
BODY_TIMEOUT_S = 10.0  # s for a request's body, once its headers are in
PING_S = 15.0
LOCAL_HOSTS = ("127.0.0.1", "localhost", "[::1]")


#: on a refusal: the connection closed, so that a stranger holds nothing between tries
CLOSE = {"Connection": "close"}


def _depth(v) -> int:
    """How deep a parsed JSON value nests (a scalar: 0), without recursing."""
    deepest, todo = 0, [(v, 1)]
    while todo:
        v, d = todo.pop()
        items = v.values() if isinstance(v, dict) else v if isinstance(v, list) else None
        if items is not None:
            deepest = max(deepest, d)
            todo.extend((x, d + 1) for x in items)
    return deepest


def _error(status: int, msg: str, headers: dict | None = None) -> JSONResponse:
    return JSONResponse({"ok": False, "error": msg}, status_code=status, headers=headers)


class Guard:
    """ASGI middleware: the token, or on loopback the Host (see module doc)."""

    def __init__(self, app, token: str | None, loopback: bool, address: str = "127.0.0.1"):
        self.app = app
        self.token = token
        self.loopback = loopback
        bound = f"[{address}]" if ":" in address else address  # as a Host names it
        self.hosts = LOCAL_HOSTS + ((bound,) if bound not in LOCAL_HOSTS else ())

    def _ok(self, given: str | None) -> bool:
        return given is not None and secrets.compare_digest(given.encode(), self.token.encode())

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        if self.token is None:
            host = headers.get("host", "")
            name = host.rsplit(":", 1)[0] if not host.endswith("]") else host
            if self.loopback and name not in self.hosts:
                resp = Response(
                    f"insd: this page answers to {', '.join(self.hosts)} only, not {host!r}\n",
                    status_code=421,
                    media_type="text/plain",
                    headers=CLOSE,
                )
                return await resp(scope, receive, send)
            return await self.app(scope, receive, send)
        query = parse_qsl(scope.get("query_string", b"").decode("latin-1"))
        given = dict(query).get("token")
        if self._ok(given):
            if scope["method"] == "GET" and not scope["path"].startswith("/api/"):
                rest = urlencode([(k, v) for k, v in query if k != "token"])
                resp = Response(
                    status_code=303,
                    headers={
                        "Location": scope["path"] + (f"?{rest}" if rest else ""),
                        "Set-Cookie": f"{COOKIE}={self.token}; Path=/; HttpOnly; SameSite=Lax; "
                        f"Max-Age={COOKIE_AGE_S}",
                        "Cache-Control": "no-store",
                    },
                )
                return await resp(scope, receive, send)
            return await self.app(scope, receive, send)
        auth = headers.get("authorization", "")
        if auth.lower().startswith("bearer ") and self._ok(auth[7:].strip()):
            return await self.app(scope, receive, send)
        cookies = dict(
            c.strip().split("=", 1) for c in headers.get("cookie", "").split(";") if "=" in c
        )
        if self._ok(cookies.get(COOKIE)):
            return await self.app(scope, receive, send)
        if scope["path"].startswith("/api/"):
            resp = _error(
                401,
                "this page needs its token: ?token=TOKEN once, or the header "
                "Authorization: Bearer TOKEN (the daemon logs it at start)",
                CLOSE,
            )
        else:
            resp = Response(_NEEDS_TOKEN, status_code=401, media_type="text/html", headers=CLOSE)
        return await resp(scope, receive, send)


_NEEDS_TOKEN = """<!doctype html><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>insd: token needed</title>
<body style="font: 20px/1.4 system-ui, sans-serif; margin: 1.5em">
<h1>insd needs the page's token</h1>
<p>Open the address the daemon printed when it started, the one ending in
<code>?token=...</code> (<code>journalctl -u insd | grep "web page"</code>), or ask for
the token set in <code>[web] token</code>. The phone then remembers it.</p>
"""


def make_app(setup: WebSetup, follow_stream: bool = True) -> Starlette:
    """The page's app for ``setup``. With ``follow_stream`` (the default) it subscribes
    to the daemon's stream while it runs (its lifespan); ``app.state.live`` is the
    :class:`Live` state either way."""
    live = Live(setup)
    export_lock = asyncio.Lock()
    links: dict = {}

    @contextlib.asynccontextmanager
    async def lifespan(app):
        ctx = zmq.asyncio.Context()
        links["control"] = ControlLink(ctx, setup.control)
        task = asyncio.create_task(follow(ctx, setup.stream, live)) if follow_stream else None
        try:
            yield
        finally:
            if task is not None:
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await task
            ctx.destroy(0)

    async def command(req: dict) -> JSONResponse:
        try:
            reply = await links["control"].request(req)
        except DaemonUnreachable as e:
            return _error(503, str(e))
        return JSONResponse(reply, status_code=200 if reply.get("ok") else 400)

    async def body(request: Request) -> dict | JSONResponse:
        # answered before the body is read: the connection closes, the rest unread
        if request.headers.get("content-type", "").split(";")[0].strip() != "application/json":
            return _error(415, "send a JSON object with Content-Type: application/json", CLOSE)
        too_big = _error(413, f"a request is at most {MAX_BODY} bytes", CLOSE)
        if int(request.headers.get("content-length") or 0) > MAX_BODY:  # h11 checked digits
            return too_big
        raw = bytearray()
        try:
            async with asyncio.timeout(BODY_TIMEOUT_S):
                async for chunk in request.stream():  # chunked too: no more than the limit
                    raw += chunk
                    if len(raw) > MAX_BODY:
                        return too_big
        except TimeoutError:
            return _error(
                408, f"the request's body did not come within {BODY_TIMEOUT_S:g} s", CLOSE
            )
        except ClientDisconnect:
            return Response(status_code=400)  # nobody to read it
        if not raw.strip():
            return {}
        too_deep = _error(
            400,
            f"JSON nested deeper than {MAX_DEPTH} levels: a request is a "
            'flat object, e.g. {"kind": "stop"}',
        )
        try:
            req = json.loads(raw)
        except ValueError:
            return _error(400, "not JSON")
        except RecursionError:  # "[" * 2000 fits in MAX_BODY
            return too_deep
        if _depth(req) > MAX_DEPTH:
            return too_deep
        if not isinstance(req, dict):
            return _error(400, 'a JSON object, e.g. {"kind": "stop"}')
        return req

    def commander(cmd: str):
        async def endpoint(request: Request) -> Response:
            req = await body(request)
            if isinstance(req, Response):
                return req
            return await command({**req, "cmd": cmd})

        return endpoint

    async def index(request: Request) -> Response:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def status(request: Request) -> Response:
        return await command({"cmd": "status"})

    async def track(request: Request) -> Response:
        snap = live.snapshot()
        return JSONResponse({k: snap[k] for k in ("survey", "points", "stops", "pos")})

    async def survey_list(request: Request) -> Response:
        return JSONResponse(
            {
                "ok": True,
                "recording": live.survey or None,
                "directory": setup.recordings is not None,
                "surveys": surveys.list_surveys(setup.recordings, live.survey),
            }
        )

    async def survey_export(request: Request) -> Response:
        sid = request.path_params["sid"]
        fmt = request.query_params.get("format", "")
        if fmt not in FORMATS or fmt not in surveys.MEDIA:
            return _error(400, f"format {fmt!r}: one of {', '.join(FORMATS)}")
        if setup.recordings is None:
            return _error(404, "this daemon records nothing ([recording] enabled = false)")
        async with export_lock:  # one replay at a time: the board has two cores
            try:
                ex = await surveys.export(setup.recordings, sid, fmt, live=live.survey)
            except surveys.SurveyRefused as e:
                return _error(403, str(e))
            except surveys.SurveyNotFound as e:
                return _error(404, str(e))
            except surveys.ExportFailed as e:
                return _error(422, str(e))
        headers = {"Content-Disposition": f'attachment; filename="{ex.filename}"'}
        if ex.partial:
            headers["X-Insd-Partial"] = (
                "the survey is still being recorded (or was not "
                "closed): this is what is recorded so far"
            )
        return Response(ex.data, media_type=ex.media_type, headers=headers)

    async def live_events(request: Request) -> Response:
        client = live.add_client()
        if client is None:
            return _error(503, f"{setup.web.max_clients} pages are open already (web.max_clients)")

        async def stream():
            try:
                yield b"retry: 2000\n\n"
                while True:
                    if client.lagged:
                        live.resync(client)
                    try:
                        item = await asyncio.wait_for(client.queue.get(), PING_S)
                    except TimeoutError:
                        item = b": ping\n\n"
                    yield item
            finally:
                live.remove_client(client)

        return StreamingResponse(
            stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"}
        )

    routes = [
        Route("/", index),
        Route("/api/live", live_events),
        Route("/api/track", track),
        Route("/api/status", status),
        Route("/api/mark", commander("mark"), methods=["POST"]),
        Route("/api/known-point", commander("known-point"), methods=["POST"]),
        Route("/api/same-as", commander("same-as"), methods=["POST"]),
        Route("/api/relevel", commander("relevel"), methods=["POST"]),
        Route("/api/new-survey", commander("new-survey"), methods=["POST"]),
        Route("/api/surveys", survey_list),
        Route("/api/surveys/{sid}/export", survey_export),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ]
    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.live = live
    app.add_middleware(
        Guard, token=setup.token, loopback=setup.web.loopback, address=setup.web.address
    )
    return app
