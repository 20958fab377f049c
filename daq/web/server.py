"""The page's process: ``python -m daq.web.server --setup FILE --fd N`` (started by the
daemon, ``daq.web.launcher``), or :func:`serve` (``insd web``).

It serves :func:`daq.web.app.make_app` with uvicorn (plain asyncio and h11: pure Python,
nothing compiled at run time) on the listening socket it is handed, at a lower
scheduling priority than the daemon's, and exits when uvicorn is told to (SIGTERM,
SIGINT) or when its stdin reaches its end (the daemon is gone). Its connections are
limited (:mod:`daq.web.connections`: header deadline, waiting connections, open files)
and so is its log (:class:`RateLimit`): whatever a client of the open Wi-Fi sends, the
journal gets a few lines a minute of it.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import sys
import threading
import time

from daq.web.config import WebSetup

log = logging.getLogger("insd.web")
#: the loggers a client can make speak: asyncio's (accept errors), uvicorn's (bad
#: requests, the app's exceptions), ours
NOISY = ("asyncio", "uvicorn.error", "insd.web")


class RateLimit(logging.Filter):
    """At most ``burst`` records of one kind (logger and first line of the message) per
    ``window_s``; the first one let through after a window says how many were left out."""

    def __init__(self, burst: int = 5, window_s: float = 60.0, clock=time.monotonic):
        super().__init__()
        self.burst, self.window_s, self.clock = burst, window_s, clock
        self._seen: dict[tuple, list] = {}  # kind -> [window start, let through, left out]

    def filter(self, record: logging.LogRecord) -> bool:
        msg = record.msg if isinstance(record.msg, str) else type(record.msg).__name__
        key = (record.name, msg.split("\n", 1)[0][:120])
        now = self.clock()
        seen = self._seen.get(key)
        if seen is None or now - seen[0] >= self.window_s:
            left_out = seen[2] if seen else 0
            if len(self._seen) > 1000:  # kinds are few; an unbounded table is not
                self._seen.clear()
            self._seen[key] = [now, 1, 0]
            if left_out:
                record.msg = (
                    f"{msg} [and {left_out} more like it in the last "
                    f"{self.window_s:.0f} s, not logged]"
                )
            return True
        if seen[1] < self.burst:
            seen[1] += 1
            return True
        seen[2] += 1
        return False


def limit_logs(burst: int = 5, window_s: float = 60.0) -> RateLimit:
    """Put one :class:`RateLimit` on each of the loggers in :data:`NOISY`."""
    f = RateLimit(burst, window_s)
    for name in NOISY:
        logger = logging.getLogger(name)
        for old in [x for x in logger.filters if isinstance(x, RateLimit)]:
            logger.removeFilter(old)
        logger.addFilter(f)
    return f


def uvicorn_config(app, limits=None):
    """uvicorn's configuration of the page's server: h11, its connections within
    ``limits`` (``daq.web.connections.Limits``; by default within the open files limit)."""
    import uvicorn

    from daq.web.connections import BACKLOG, MAX_HEADER_BYTES, Limits, protocol_class

    return uvicorn.Config(
        app,
        log_level="warning",
        access_log=False,
        lifespan="on",
        loop="asyncio",
        http=protocol_class(limits or Limits.for_open_files()),
        ws="none",
        timeout_graceful_shutdown=1,
        timeout_keep_alive=5,
        backlog=BACKLOG,
        h11_max_incomplete_event_size=MAX_HEADER_BYTES,
        server_header=False,
        proxy_headers=False,
    )


def _server(setup: WebSetup, sock: socket.socket):
    import uvicorn

    from daq.web.app import make_app

    config = uvicorn_config(make_app(setup))
    limit_logs()  # after the config: it sets uvicorn's logging up
    return uvicorn.Server(config), [sock]


def serve(setup: WebSetup, sock: socket.socket, watch_stdin: bool = False) -> int:
    """Serve the page on the listening ``sock`` until told to stop."""
    server, socks = _server(setup, sock)
    if watch_stdin:

        def watch():
            try:
                while sys.stdin.buffer.read(4096):
                    pass
            except (OSError, ValueError):
                pass
            server.should_exit = True  # the daemon has gone

        threading.Thread(target=watch, name="stdin-watch", daemon=True).start()
    server.run(sockets=socks)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m daq.web.server")
    ap.add_argument("--setup", required=True, help="the setup JSON the daemon wrote")
    ap.add_argument("--fd", type=int, required=True, help="the listening socket's descriptor")
    ap.add_argument("--nice", type=int, default=0, help="lower the priority this much")
    a = ap.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING, format="%(levelname)s %(message)s", stream=sys.stderr
    )
    if a.nice:
        try:
            os.nice(a.nice)
        except OSError:
            pass
    with open(a.setup) as f:
        setup = WebSetup.from_dict(json.load(f))
    sock = socket.socket(fileno=a.fd)
    return serve(setup, sock, watch_stdin=True)


if __name__ == "__main__":
    sys.exit(main())
