"""The daemon's NMEA 0183 output: :class:`NmeaServer` serves the sentences
(``daq.outputs.nmea``) on TCP (many clients, never blocking the caller: non-blocking
sockets, a bounded buffer per client, a stalled client is dropped and counted) and
optionally on a pseudo-terminal behind a stable symlink for apps that only read serial
ports; :class:`NmeaFeed` is the loop's one call, a batch of positions in, sentences out.
"""

from __future__ import annotations

import errno
import logging
import os
import socket
import termios
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from daq.outputs.nmea import (
    DEFAULT_ENDPOINT,
    Fix,
    NmeaConfig,
    RateGate,
    parse_endpoint,
    sentences,
    speed_course,
)

log = logging.getLogger("insd")
#: the listen backlog at least (the kernel caps it at net.core.somaxconn)
MIN_BACKLOG = 128
#: accept's errors that are this process's, not the client's
OUT_OF_RESOURCES = (errno.EMFILE, errno.ENFILE, errno.ENOBUFS, errno.ENOMEM)


class NmeaError(RuntimeError):
    """The NMEA output cannot start; the message names the configuration field."""


@dataclass
class _Client:
    sock: socket.socket
    peer: str
    buf: bytearray


class NmeaServer:
    """NMEA sentences to every connected TCP client, and optionally to a pseudo-terminal.

    Single-threaded and non-blocking: :meth:`send` (and :meth:`poll`) accept waiting
    clients, queue the batch for each, write what each socket takes now and return. A
    client whose queue passes ``max_buffer`` bytes (it stopped reading) is dropped and
    counted in ``stats["dropped"]``; the caller never waits on it. Clients may connect
    at any time and get the next batch. What a client sends is read and discarded.
    The listen backlog (``listen_backlog``) holds every client up to twice ``max_clients``
    (at least 128) until the next call: past ``max_clients`` each is refused (closed) at
    that call, not left connected and never served. One call accepts at most a backlog
    of them, and none while the process is out of file descriptors (the next call tries
    again): a flood of connections never holds the caller.

    The pty (``pty_link``): a raw pseudo-terminal whose slave is reached through the
    stable symlink ``pty_link`` (replaced atomically). While no app reads it, stale
    sentences are flushed so a reader that opens it later starts with fresh ones.

    ``bind()`` opens the socket (and the pty) and raises :class:`NmeaError` naming
    ``field`` when the port is in use, so a daemon can check before starting anything.
    """

    def __init__(
        self,
        endpoint: str = DEFAULT_ENDPOINT,
        *,
        pty_link: str | None = None,
        max_buffer: int = 64 * 1024,
        max_clients: int = 16,
        sndbuf: int = 16 * 1024,
        field: str = "nmea.endpoint",
    ):
        self.endpoint = endpoint
        self.field = field
        self.host, self.port = parse_endpoint(endpoint, field)
        self.pty_link = pty_link
        self.max_buffer = int(max_buffer)
        self.max_clients = int(max_clients)
        self.sndbuf = int(sndbuf)
        self.listen_backlog = max(MIN_BACKLOG, 2 * self.max_clients)
        self._listener: socket.socket | None = None
        self._clients: list[_Client] = []
        self._pty = None
        self.stats = {
            "clients": 0,
            "accepted": 0,
            "refused": 0,
            "dropped": 0,
            "closed": 0,
            "batches": 0,
            "bytes": 0,
            "pty_flushed": 0,
            "unheard": 0,
            "accept_failed": 0,
        }

    @classmethod
    def from_config(cls, cfg: NmeaConfig) -> NmeaServer:
        return cls(cfg.endpoint, pty_link=cfg.pty, max_clients=cfg.max_clients)

    # -- lifecycle --------------------------------------------------------------------
    def bind(self) -> NmeaServer:
        """Listen on the endpoint (and open the pty); NmeaError naming the field if not."""
        if self._listener is not None:
            return self
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        s = socket.socket(family, socket.SOCK_STREAM)
        try:
            # a restarted daemon rebinds past old connections in TIME_WAIT; a live
            # listener on the port still makes bind fail (Linux)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((self.host, self.port))
            s.listen(self.listen_backlog)
            s.setblocking(False)
        except OSError as e:
            s.close()
            raise NmeaError(self._bind_message(e)) from e
        self._listener = s
        self.port = s.getsockname()[1]
        from daq.security import is_local

        if not is_local(self.endpoint):  # the config allowed it (nmea.allow_remote)
            log.warning(
                "NMEA on %s, beyond loopback: it has no authentication, anyone who "
                "reaches the port reads the positions",
                self.endpoint,
            )
        if self.pty_link:
            try:
                from hal.pty import PtyPair

                self._pty = PtyPair(self.pty_link)
            except OSError as e:
                self.close()
                raise NmeaError(f"nmea.pty: cannot make {self.pty_link}: {e.strerror}") from e
        return self

    def _bind_message(self, e: OSError) -> str:
        where = f"{self.field}: {self.endpoint}"
        if e.errno == errno.EADDRINUSE:
            return f"{where}: port {self.port} is in use (another insd, gpsd or NMEA server?)"
        if e.errno == errno.EACCES:
            return f"{where}: permission denied (ports below 1024 need privileges)"
        if e.errno == errno.EADDRNOTAVAIL:
            return f"{where}: {self.host} is not an address of this machine"
        if isinstance(e, socket.gaierror):
            return f"{where}: unknown host {self.host!r}"
        return f"{where}: cannot listen: {e.strerror or e}"

    @property
    def address(self) -> tuple[str, int]:
        """(host, port) listened on (the real port when the endpoint asked for 0)."""
        return self.host, self.port

    @property
    def backlog(self) -> bool:
        """Whether some client has queued bytes its socket did not take yet."""
        return any(c.buf for c in self._clients)

    @property
    def pty_path(self) -> str | None:
        """The path serial apps open (the symlink), or None."""
        return self._pty.path if self._pty is not None else None

    def close(self) -> None:
        for c in self._clients:
            c.sock.close()
        self._clients.clear()
        self.stats["clients"] = 0
        if self._listener is not None:
            self._listener.close()
            self._listener = None
        if self._pty is not None:
            self._pty.close()
            self._pty = None

    def __enter__(self) -> NmeaServer:
        return self.bind()

    def __exit__(self, *exc) -> None:
        self.close()

    # -- the loop's calls -------------------------------------------------------------
    def send(self, lines: Iterable[str]) -> None:
        """Queue sentences (without line endings; CR LF is added) for every client and
        the pty, write what can be written now, return. Never blocks."""
        data = "".join(line + "\r\n" for line in lines).encode("ascii")
        self._accept()
        if data:
            self.stats["batches"] += 1
            for c in self._clients:
                c.buf += data
            self._write_pty(data)
        self._flush()

    def poll(self) -> None:
        """Accept waiting clients and write queued bytes, without new sentences."""
        self._accept()
        self._flush()

    def listeners(self) -> int:
        """Accept waiting clients; the clients, and the pty if there is one (whether an
        app reads it cannot be told: it is written to all along)."""
        self._accept()
        return len(self._clients) + (self._pty is not None)

    # -- internals --------------------------------------------------------------------
    def _accept(self) -> None:
        if self._listener is None:
            raise NmeaError(f"{self.field}: the NMEA server is not bound (call bind())")
        for _ in range(self.listen_backlog):  # what waits now, not a flood's next ones
            try:
                sock, peer = self._listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            except OSError as e:
                if e.errno in OUT_OF_RESOURCES:  # it stays queued: the next call tries
                    self.stats["accept_failed"] += 1
                    return
                continue  # ECONNABORTED and kin: that client is gone already
            if len(self._clients) >= self.max_clients:
                sock.close()
                self.stats["refused"] += 1
                continue
            sock.setblocking(False)
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, self.sndbuf)
                sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            except OSError:
                pass
            self._clients.append(_Client(sock, f"{peer[0]}:{peer[1]}", bytearray()))
            self.stats["accepted"] += 1

    def _flush(self) -> None:
        keep = []
        for c in self._clients:
            alive = self._drain_input(c) and self._write(c)
            if alive and len(c.buf) > self.max_buffer:
                self.stats["dropped"] += 1  # stalled: it stopped reading
                alive = False
            if alive:
                keep.append(c)
            else:
                c.sock.close()
        self._clients = keep
        self.stats["clients"] = len(keep)

    def _drain_input(self, c: _Client) -> bool:
        """Read and discard what the client sent; False once it has hung up."""
        try:
            if c.sock.recv(4096) == b"":
                self.stats["closed"] += 1
                return False
        except (BlockingIOError, InterruptedError):
            pass
        except OSError:
            self.stats["closed"] += 1
            return False
        return True

    def _write(self, c: _Client) -> bool:
        while c.buf:
            try:
                n = c.sock.send(c.buf, socket.MSG_NOSIGNAL)
            except (BlockingIOError, InterruptedError):
                return True
            except OSError:
                self.stats["closed"] += 1
                return False
            del c.buf[:n]
            self.stats["bytes"] += n
        return True

    def _write_pty(self, data: bytes) -> None:
        if self._pty is None or self._pty.master_fd < 0:
            return
        fd = self._pty.master_fd
        try:
            for _ in range(16):  # what the app wrote (gpsd probes devices): discarded
                if not os.read(fd, 4096):
                    break
        except OSError:
            pass
        try:
            n = os.write(fd, data)
        except BlockingIOError:
            n = 0
        except OSError:
            return
        if n < len(data):
            # nobody reads the serial side: drop what waits there (a partial sentence
            # included) so a reader that opens it later starts with fresh sentences
            try:
                termios.tcflush(fd, termios.TCIOFLUSH)
                os.write(fd, data)
            except OSError:
                pass
            self.stats["pty_flushed"] += 1


class NmeaFeed:
    """The daemon loop's one call: a batch of positions in, sentences out.

    ``feed`` takes the batch's per-sample arrays (``utc`` Unix s; ``xyz`` (n,3) m and
    ``vel`` (n,3) m/s in Σ(XYZ): X magnetic north, Y west, Z up; ``sigma_h``,
    ``sigma_v`` m; ``valid``), picks ``cfg.rate_hz`` of them on UTC, turns them into
    WGS84 and true course through ``daq.outputs.geodesy`` and sends their sentences to
    ``server``. Returns the number of fixes sent: none while no client is connected
    and there is no pty (counted in ``server.stats["unheard"]``). NMEA needs the origin
    on the Earth. ``aid``: the survey's GNSS (``daq.daemon.gnss.GnssBridge``, set by the
    pipeline): a sample within its ``lost_after`` of the latest fix the filter took
    says that fix's quality in GGA (and RMC's and VTG's mode), else 6 (dead reckoning).
    """

    def __init__(self, cfg: NmeaConfig, origin, server: NmeaServer):
        if origin is None:
            raise NmeaError(
                "nmea: NMEA needs the survey's origin on the Earth (navigation.origin "
                "latitude, longitude, height)"
            )
        self.cfg, self.origin, self.server = cfg, origin, server
        self.gate = RateGate(cfg.rate_hz)
        self.aid = None

    # the pipeline's observer calls (daq.daemon.pipeline): states go out, the rest is not NMEA's
    def states(self, st, valid, utc) -> None:
        quality = None
        used = getattr(self.aid, "last_used", None)
        if used is not None:
            from daq.outputs.nmea import quality_of

            aided = np.asarray(st.t) - used.t <= self.aid.cfg.lost_after
            quality = np.where(aided, quality_of(used.status), 6)
        self.feed(utc, st.pos, st.vel, st.sigma_h, st.sigma_v, valid, quality)

    def segment(self, seg) -> None:
        pass

    def known_point(self, name, t, r, sigma=None) -> None:
        pass

    def feed(self, utc, xyz, vel, sigma_h, sigma_v, valid, quality=None) -> int:
        picks = self.gate.pick(utc)
        if picks.size == 0:
            if self.server.backlog:  # else nothing to write: clients come at the next fix
                self.server.poll()
            return 0
        if not self.server.listeners():
            # nobody to read them: the gate has moved on and nothing is formatted (a
            # fix's sentences cost half a millisecond of the loop); a client that
            # connects gets the next fix
            self.server.stats["unheard"] += int(picks.size)
            return 0
        from daq.outputs.geodesy import local_to_enu, local_to_geodetic

        utc = np.asarray(utc, float)[picks]
        lat, lon, h = local_to_geodetic(np.asarray(xyz, float)[picks], self.origin)
        enu = local_to_enu(np.asarray(vel, float)[picks], self.origin.declination)
        speed, course = speed_course(enu)
        sh = np.asarray(sigma_h, float)[picks]
        sv = np.asarray(sigma_v, float)[picks]
        ok = np.asarray(valid, bool)[picks]
        q = np.full(picks.size, 6) if quality is None else np.asarray(quality)[picks]
        lines = []
        for j in range(picks.size):
            fix = Fix(
                float(utc[j]),
                float(lat[j]),
                float(lon[j]),
                float(h[j]),
                float(speed[j]),
                float(course[j]),
                float(sh[j]),
                float(sv[j]),
                bool(ok[j]),
                int(q[j]),
            )
            lines += sentences(fix, self.cfg.talker, self.cfg.sentences, self.origin.declination)
        self.server.send(lines)
        return int(picks.size)
