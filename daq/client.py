"""A small client for downstream apps: subscribe to the stream, talk to the daemon.

::

    from daq.client import Control, subscribe

    for topic, msg in subscribe(topics=["pos"]):       # blocks; dicts, validated
        print(msg["northing"], msg["westing"], msg["elevation"], msg["valid"])

    ctl = Control()                                    # tcp://127.0.0.1:5558
    ctl.mark("stop"); ctl.status(); ctl.new_survey(); ctl.relevel()

Messages are ``[topic, JSON]``; every payload has ``schema`` and ``seq`` (see
``daq.payloads`` and the JSON Schemas in ``schemas/``). A jump in ``seq`` means the
subscriber missed messages (it was too slow: the daemon never waits for it).

An endpoint beyond loopback speaks CURVE (``daq.security``): give the daemon's public key
(``server_key``: Z85 text, or read one with ``daq.security.load_public``) and, when the
daemon lists its clients, this client's keypair (``keypair``: public, secret; from
``daq.security.load_keypair``)::

    from daq.security import load_keypair, load_public

    srv = load_public("server.key")
    for topic, msg in subscribe("tcp://trailer:5559", server_key=srv,
                                keypair=load_keypair("tablet.key_secret")):
        ...
    Control("tcp://trailer:5560", server_key=srv, keypair=load_keypair("tablet.key_secret"))

Without the right key nothing arrives: the stream stays silent, a request times out.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Iterator

import zmq

STREAM = "tcp://127.0.0.1:5557"
CONTROL = "tcp://127.0.0.1:5558"


class DaemonUnreachable(ConnectionError):
    """No reply from the control socket within the timeout."""


def subscribe(
    endpoint: str = STREAM,
    topics: Iterable[str] | None = None,
    timeout: float | None = None,
    validate: bool = False,
    context: zmq.Context | None = None,
    raw: bool = False,
    server_key: bytes | str | None = None,
    keypair: tuple[bytes, bytes] | None = None,
    on_silence: Callable[[float], None] | None = None,
    silence: float = 3.0,
) -> Iterator[tuple[str, dict | bytes]]:
    """Yield ``(topic, payload)`` as they arrive (``payload`` a dict, or the JSON bytes
    with ``raw``). ``timeout`` s without a message ends the iteration (None: never).
    ``server_key``, ``keypair``: CURVE (module docstring). ``on_silence(s)`` is called
    once each time ``silence`` s pass without a message (the stream says nothing of a
    daemon that is not there: a SUB socket connects in the background)."""
    ctx = context or zmq.Context.instance()
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    if server_key is not None:
        from daq.security import connect_curve

        connect_curve(sock, server_key, keypair)
    for t in topics or [""]:
        sock.setsockopt(zmq.SUBSCRIBE, t.encode())
    sock.connect(endpoint)
    try:
        while True:
            if not _wait(sock, timeout, on_silence, silence):
                return
            topic, data = sock.recv_multipart()
            name = topic.decode()
            if validate:
                from daq.payloads import parse

                parse(name, data)
            yield name, (data if raw else json.loads(data))
    finally:
        sock.close()


def _wait(sock, timeout: float | None, on_silence, silence: float) -> bool:
    """Wait for a message: False after ``timeout`` s without one (None: never);
    ``on_silence`` told once when ``silence`` s have passed first."""
    if on_silence is not None and (timeout is None or timeout > silence):
        if sock.poll(int(silence * 1000)):
            return True
        on_silence(silence)
        timeout = None if timeout is None else timeout - silence
    return bool(sock.poll(None if timeout is None else int(timeout * 1000)))


class Control:
    """Requests to the daemon's REP socket (JSON in, JSON out)."""

    def __init__(
        self,
        endpoint: str = CONTROL,
        timeout: float = 2.0,
        context=None,
        server_key: bytes | str | None = None,
        keypair: tuple[bytes, bytes] | None = None,
    ):
        """``server_key``, ``keypair``: CURVE, for a control socket beyond loopback (the
        module docstring)."""
        self.endpoint = endpoint
        self.timeout = timeout
        self.context = context or zmq.Context.instance()
        self.server_key = server_key
        self.keypair = keypair

    def request(self, cmd: str, **args) -> dict:
        """Send one request; a fresh REQ socket each time, so a lost reply never wedges."""
        sock = self.context.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
        if self.server_key is not None:
            from daq.security import connect_curve

            connect_curve(sock, self.server_key, self.keypair)
        sock.connect(self.endpoint)
        try:
            sock.send_json({"cmd": cmd, **args})
            if not sock.poll(int(self.timeout * 1000)):
                raise DaemonUnreachable(f"no reply from {self.endpoint} in {self.timeout} s")
            return sock.recv_json()
        finally:
            sock.close()

    def mark(self, kind: str) -> dict:
        """``stop`` or ``go`` now; the reply says if the navigator accepted it."""
        return self.request("mark", kind=kind)

    def status(self) -> dict:
        return self.request("status")

    def new_survey(self) -> dict:
        return self.request("new-survey")

    def relevel(self) -> dict:
        return self.request("relevel")
