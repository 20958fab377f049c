"""The page's process: ``python -m daq.web.server --setup FILE --fd N`` (started by the
daemon, ``daq.web.launcher``), or :func:`serve` (``insd web``).

It serves :func:`daq.web.app.make_app` with uvicorn (plain asyncio and h11: pure Python,
nothing compiled at run time) on the listening socket it is handed, at a lower
scheduling priority than the daemon's, and exits when uvicorn is told to (SIGTERM,
SIGINT) or when its stdin reaches its end (the daemon is gone).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import socket
import sys
import threading

from daq.web.config import WebSetup

log = logging.getLogger("insd.web")


def _server(setup: WebSetup, sock: socket.socket):
    import uvicorn

    from daq.web.app import make_app

    config = uvicorn.Config(
        make_app(setup), log_level="warning", access_log=False, lifespan="on",
        loop="asyncio", http="h11", ws="none", timeout_graceful_shutdown=1,
        server_header=False, proxy_headers=False,
    )  # fmt: skip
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
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s",
                        stream=sys.stderr)  # fmt: skip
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
