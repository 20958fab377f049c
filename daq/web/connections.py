"""The page's HTTP connections: how much of the server one client can hold.

uvicorn's h11 protocol as shipped waits for a request's headers for ever and accepts
connections until the process runs out of file descriptors (asyncio then logs
``socket.accept() out of system resource`` at every try, and spins). The trailer's Wi-Fi
is an open room: a phone with a script could do that with partial requests, token or
not, since the token is in the headers that never end. :func:`protocol_class` is that
protocol with limits (:class:`Limits`):

- **header deadline**: a connection waiting for a request (just connected, or its last
  response sent) has ``header_timeout_s`` for the whole request line and headers, or is
  closed (an idle keep-alive connection goes sooner, at uvicorn's ``timeout_keep_alive``);
- **waiting connections** (no whole request yet: nobody is known by then, with a token or
  without) at most ``max_waiting``, ``max_waiting_per_peer`` of them from one address:
  beyond, the one that has waited longest is closed. A browser sends its request with
  the connection, so a waiting connection is one that does not, not a newcomer;
- **connections** at most ``max_connections`` (kept well below the open files limit:
  :meth:`Limits.for_open_files`): beyond, the longest waiting one is closed, or if none
  waits the new one is.

A request with both ``Content-Length`` and ``Transfer-Encoding`` is refused (400, closed):
h11 frames it by its chunks, something in front of the page might by its length, and a
second request could hide in the first's body.

``stats`` counts what was closed, and why.
"""

from __future__ import annotations

import asyncio
import resource
from collections import Counter
from dataclasses import dataclass, field

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

HEADER_TIMEOUT_S = 10.0
MAX_WAITING = 64
MAX_WAITING_PER_PEER = 16
MAX_CONNECTIONS = 512
#: the listen backlog and so the most connections asyncio accepts in one go, before the
#: protocol sees any of them
BACKLOG = 128
#: file descriptors left for the rest (ZeroMQ, the export's pipes, the static files) and
#: for connections accepted but not counted yet (a few backlogs)
FD_RESERVE = 3 * BACKLOG
#: the request line and headers, at most (h11's incomplete event size)
MAX_HEADER_BYTES = 16 * 1024


@dataclass(frozen=True)
class Limits:
    """What one page's server lets its clients hold (see the module doc)."""

    header_timeout_s: float = HEADER_TIMEOUT_S
    max_waiting: int = MAX_WAITING
    max_waiting_per_peer: int = MAX_WAITING_PER_PEER
    max_connections: int = MAX_CONNECTIONS

    @classmethod
    def for_open_files(cls, **kw) -> Limits:
        """The limits with ``max_connections`` within this process's open files limit."""
        soft, _ = resource.getrlimit(resource.RLIMIT_NOFILE)
        cap = MAX_CONNECTIONS if soft == resource.RLIM_INFINITY else soft - FD_RESERVE
        return cls(**{"max_connections": max(16, min(MAX_CONNECTIONS, cap)), **kw})


@dataclass
class _Registry:
    limits: Limits
    open: int = 0  # protocols made and not yet lost (their descriptors are open)
    waiting: dict = field(default_factory=dict)  # protocol -> None, the oldest first
    peers: dict = field(default_factory=dict)  # address -> {protocol: None}
    stats: Counter = field(default_factory=Counter)

    def evict_oldest(self, among: dict, why: str) -> bool:
        for p in among:
            p.drop(why)
            return True
        return False


class _Conn:
    """The h11 connection, telling its protocol when a request's headers are in."""

    def __init__(self, conn, owner: LimitedH11Protocol):
        self._conn = conn
        self._owner = owner

    def next_event(self):
        ev = self._conn.next_event()
        if isinstance(ev, h11.Request):
            self._owner.headers_in(ev)
        return ev

    def __getattr__(self, name):
        return getattr(self._conn, name)


class LimitedH11Protocol(H11Protocol):
    """uvicorn's h11 protocol within a :class:`_Registry`'s limits (a subclass per
    server: :func:`protocol_class`)."""

    registry: _Registry

    def __init__(self, *args, **kw):
        super().__init__(*args, **kw)
        self.conn = _Conn(self.conn, self)
        self.registry.open += 1
        self._lost = False
        self._peer = ""
        self._timer: asyncio.TimerHandle | None = None

    # -- the states ----------------------------------------------------------------------
    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        reg = self.registry
        self._peer = self.client[0] if self.client else ""
        if reg.open > reg.limits.max_connections and not reg.evict_oldest(
            reg.waiting, "connections"
        ):
            self.drop("refused")
            return
        self._wait()

    def _wait(self) -> None:
        """Waiting for a request: the header deadline, and the caps on waiting ones."""
        if self._lost or self.transport.is_closing():
            return
        reg = self.registry
        self._cancel_timer()
        self._timer = self.loop.call_later(reg.limits.header_timeout_s, self.drop, "timeout")
        reg.waiting[self] = None
        mine = reg.peers.setdefault(self._peer, {})
        mine[self] = None
        while len(mine) > reg.limits.max_waiting_per_peer:
            reg.evict_oldest(mine, "per-peer")
        while len(reg.waiting) > reg.limits.max_waiting:
            reg.evict_oldest(reg.waiting, "waiting")

    def _served(self) -> None:
        self._cancel_timer()
        reg = self.registry
        reg.waiting.pop(self, None)
        mine = reg.peers.get(self._peer)
        if mine is not None:
            mine.pop(self, None)
            if not mine:
                del reg.peers[self._peer]

    def _cancel_timer(self) -> None:
        if self._timer is not None:
            self._timer.cancel()
            self._timer = None

    def headers_in(self, event) -> None:
        """A whole request line and headers came (from the h11 connection)."""
        self._served()
        names = {name.lower() for name, _ in event.headers}
        if b"content-length" in names and b"transfer-encoding" in names:
            # h11 frames it by the chunks; something in front of the page could take the
            # length: a request smuggled inside another (RFC 9112 6.1: may be refused)
            self.registry.stats["framing"] += 1
            raise h11.RemoteProtocolError("both Content-Length and Transfer-Encoding")

    def drop(self, why: str) -> None:
        """Close the connection (``why``: counted in the registry's stats)."""
        self._served()
        self.registry.stats[why] += 1
        if not self.transport.is_closing():
            self.transport.close()

    # -- uvicorn's calls -----------------------------------------------------------------
    def on_response_complete(self) -> None:
        self._wait()  # before uvicorn reads a pipelined request
        super().on_response_complete()

    def connection_lost(self, exc) -> None:
        if not self._lost:
            self._lost = True
            self._served()
            self.registry.open -= 1
        super().connection_lost(exc)


def protocol_class(limits: Limits) -> type[LimitedH11Protocol]:
    """An h11 protocol class for one server, its connections within ``limits``."""
    return type("PageH11Protocol", (LimitedH11Protocol,), {"registry": _Registry(limits)})
