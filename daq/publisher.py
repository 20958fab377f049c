"""The ZeroMQ PUB side of the stream: ``[topic, JSON]`` messages that never wait.

A PUB socket drops messages for a subscriber whose queue (``SNDHWM``) is full, and
every send here is ``NOBLOCK``: a slow or vanished subscriber costs that subscriber
messages, never the daemon time. Sends that could not be queued at all are
counted in :attr:`Publisher.drops`.
"""

from __future__ import annotations

import os
from pathlib import Path

import zmq

from daq.payloads import _Msg


def ipc_endpoint(name: str = "stream.sock") -> str | None:
    """``ipc://$RUNTIME_DIRECTORY/<name>`` (systemd's RuntimeDirectory), else None."""
    rd = os.environ.get("RUNTIME_DIRECTORY", "").split(":")[0]
    return f"ipc://{Path(rd) / name}" if rd else None


class Publisher:
    """A PUB socket bound to ``endpoints``; ``send(topic, msg)``."""

    def __init__(
        self,
        endpoints: list[str],
        sndhwm: int = 1000,
        context: zmq.Context | None = None,
        linger_ms: int = 200,
    ):
        self.context = context or zmq.Context.instance()
        self.sock = self.context.socket(zmq.PUB)
        self.sock.setsockopt(zmq.SNDHWM, sndhwm)
        self.sock.setsockopt(zmq.LINGER, linger_ms)
        self.sock.setsockopt(zmq.IMMEDIATE, 0)
        self.endpoints: list[str] = []
        for e in endpoints:
            self.sock.bind(e)
            self.endpoints.append(self.sock.getsockopt_string(zmq.LAST_ENDPOINT))
        self.sent = 0
        self.drops = 0
        self.seq = {"pos": 0, "seg": 0, "event": 0, "status": 0}

    def next_seq(self, topic: str) -> int:
        s = self.seq[topic]
        self.seq[topic] = s + 1
        return s

    def send(self, topic: str, msg: _Msg | bytes) -> bool:
        """Queue one message; False (and counted) if it could not be queued."""
        data = msg if isinstance(msg, bytes) else msg.to_json()
        try:
            self.sock.send_multipart((topic.encode(), data), flags=zmq.NOBLOCK, copy=True)
        except zmq.Again:
            self.drops += 1
            return False
        self.sent += 1
        return True

    def close(self) -> None:
        self.sock.close()
