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
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator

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
) -> Iterator[tuple[str, dict | bytes]]:
    """Yield ``(topic, payload)`` as they arrive (``payload`` a dict, or the JSON bytes
    with ``raw``). ``timeout`` s without a message ends the iteration (None: never)."""
    ctx = context or zmq.Context.instance()
    sock = ctx.socket(zmq.SUB)
    sock.setsockopt(zmq.LINGER, 0)
    for t in topics or [""]:
        sock.setsockopt(zmq.SUBSCRIBE, t.encode())
    sock.connect(endpoint)
    try:
        while True:
            if timeout is not None and not sock.poll(int(timeout * 1000)):
                return
            topic, data = sock.recv_multipart()
            name = topic.decode()
            if validate:
                from daq.payloads import parse

                parse(name, data)
            yield name, (data if raw else json.loads(data))
    finally:
        sock.close()


class Control:
    """Requests to the daemon's REP socket (JSON in, JSON out)."""

    def __init__(self, endpoint: str = CONTROL, timeout: float = 2.0, context=None):
        self.endpoint = endpoint
        self.timeout = timeout
        self.context = context or zmq.Context.instance()

    def request(self, cmd: str, **args) -> dict:
        """Send one request; a fresh REQ socket each time, so a lost reply never wedges."""
        sock = self.context.socket(zmq.REQ)
        sock.setsockopt(zmq.LINGER, 0)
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
