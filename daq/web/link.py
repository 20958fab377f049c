"""The page's process's two sockets to the daemon (asyncio, ``zmq.asyncio``).

- :func:`follow`: a SUB socket on the stream, every message handed to
  :class:`daq.web.live.Live`, and its ``tick`` at ``update_hz``.
- :class:`ControlLink`: requests to the control socket, answered by the daemon's
  ``daq.daemon.control`` handlers (a fresh REQ socket each, so a lost reply never wedges the
  next one).
"""

from __future__ import annotations

import asyncio
import json
import logging

import zmq
import zmq.asyncio

from daq.web.live import Live

log = logging.getLogger("insd.web")
TOPICS = (b"pos", b"seg", b"event", b"status")


class DaemonUnreachable(ConnectionError):
    """The control socket did not answer in time."""


async def follow(ctx: zmq.asyncio.Context, endpoint: str, live: Live) -> None:
    """Feed ``live`` from the stream and tick it, until cancelled."""
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    sock.setsockopt(zmq.RCVHWM, 2000)
    for t in TOPICS:
        sock.setsockopt(zmq.SUBSCRIBE, t)
    sock.connect(endpoint)
    period = 1.0 / live.setup.web.update_hz
    loop = asyncio.get_running_loop()
    next_tick = loop.time() + period
    try:
        while True:
            timeout = max(0.0, next_tick - loop.time())
            if await sock.poll(int(timeout * 1000) + 1):
                for _ in range(1000):  # what has arrived, then the tick
                    try:
                        topic, data = await sock.recv_multipart(zmq.NOBLOCK)
                    except zmq.Again:
                        break
                    try:
                        live.on_message(topic.decode(), json.loads(data))
                    except (ValueError, KeyError, TypeError) as e:
                        log.warning("web: a %s message the page cannot use: %s", topic, e)
            if loop.time() >= next_tick:
                live.tick()
                next_tick = max(next_tick + period, loop.time())
    finally:
        sock.close(0)


class ControlLink:
    """JSON requests to the daemon's control socket."""

    def __init__(self, ctx: zmq.asyncio.Context, endpoint: str, timeout: float = 3.0):
        self.ctx = ctx
        self.endpoint = endpoint
        self.timeout = timeout

    async def request(self, req: dict) -> dict:
        """The daemon's reply; DaemonUnreachable when it does not answer in time."""
        sock = self.ctx.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        sock.connect(self.endpoint)
        try:
            await sock.send(json.dumps(req).encode())
            if not await sock.poll(int(self.timeout * 1000)):
                raise DaemonUnreachable(
                    f"the daemon did not answer in {self.timeout:g} s ({self.endpoint})"
                )
            return json.loads(await sock.recv())
        finally:
            sock.close(0)
