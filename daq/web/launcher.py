"""The daemon's side of the live page: the listening socket, the page's process.

``WebLauncher.bind()`` opens the TCP socket (before the device is opened: a port in use
stops the daemon at once, naming the field); ``start(stream, control)`` runs
``python -m daq.web.server`` with that socket, at a lower scheduling priority (and never
real time, whatever the daemon's policy: ``daq.daemon.realtime``), in a session of its own (a
Ctrl-C on the daemon's terminal is the daemon's to handle); ``poll()`` (once a second from
the daemon's loop: one ``waitpid``) restarts it with backoff when it died; ``close()``
stops it within a second. What the process needs (:class:`daq.web.config.WebSetup`) goes
in a file only the daemon's user can read (it holds the token); the process's stdin is a
pipe the daemon never writes: when the daemon goes, even killed, the pipe closes and the
page's process exits.
"""

from __future__ import annotations

import errno
import json
import logging
import os
import socket
import subprocess
import sys
import tempfile
import time

from daq.daemon import realtime
from daq.web.config import WebConfig, WebSetup

log = logging.getLogger("insd")

#: restart delays after the page's process died, s (doubling; reset after a minute up)
BACKOFF = (1.0, 60.0)
#: the scheduling priority the page's process lowers itself to (nice)
NICE = 10


class WebError(RuntimeError):
    """The page cannot be served; the message names the field."""


def connect_endpoint(endpoints: list[str]) -> str:
    """The stream endpoint a local subscriber connects to, of the PUB's bound ones:
    the ipc one if any, else the first tcp one (a wildcard address as loopback)."""
    for e in endpoints:
        if e.startswith("ipc://"):
            return e
    e = endpoints[0]
    for wild, local in (
        ("tcp://0.0.0.0:", "tcp://127.0.0.1:"),
        ("tcp://[::]:", "tcp://[::1]:"),
        ("tcp://*:", "tcp://127.0.0.1:"),
    ):
        if e.startswith(wild):
            return local + e[len(wild) :]
    return e


def bind_socket(cfg: WebConfig) -> socket.socket:
    """A listening TCP socket on ``cfg.address``:``cfg.port``; WebError naming the field."""
    family = socket.AF_INET6 if ":" in cfg.address else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((cfg.address, cfg.port))
        sock.listen(64)
    except OSError as e:
        sock.close()
        if e.errno == errno.EADDRINUSE:
            raise WebError(
                f"web.port: {cfg.address}:{cfg.port} is in use (another insd, or "
                "another server: choose another port, or [web] enabled = false)"
            ) from None
        if e.errno in (errno.EADDRNOTAVAIL, errno.EAFNOSUPPORT):
            raise WebError(
                f"web.address: {cfg.address} is not an address of this computer"
            ) from None
        if e.errno == errno.EACCES:
            raise WebError(f"web.port: {cfg.port} needs privileges (use 1024 or above)") from None
        raise WebError(f"web: cannot listen on {cfg.address}:{cfg.port}: {e.strerror}") from None
    return sock


def page_url(address: str, port: int, token: str | None = None) -> str:
    """The page's address as the crew types it (a wildcard address named as such)."""
    host = {"0.0.0.0": "THIS-COMPUTER", "::": "THIS-COMPUTER"}.get(address, address)
    if ":" in host:
        host = f"[{host}]"
    return f"http://{host}:{port}/" + (f"?token={token}" if token else "")


class WebLauncher:
    """The page's process, started and kept running by the daemon (see module doc)."""

    def __init__(self, cfg, known_points: dict | None = None, version: str = ""):
        self.cfg = cfg  # the DaemonConfig
        self.version = version
        self.web: WebConfig = cfg.web
        self.known_points = known_points or {}
        self.token, self.generated = self.web.resolved_token()
        self.sock: socket.socket | None = None
        self.proc: subprocess.Popen | None = None
        self.port = self.web.port
        self._setup_path: str | None = None
        self._delay = BACKOFF[0]
        self._started_at = 0.0
        self._restart_at: float | None = None
        self.restarts = 0

    def bind(self) -> WebLauncher:
        self.sock = bind_socket(self.web)
        self.port = self.sock.getsockname()[1]
        return self

    @property
    def url(self) -> str:
        return page_url(self.web.address, self.port, self.token)

    def start(self, stream: str, control: str) -> None:
        """Write the setup and start the process (the socket bound already)."""
        setup = WebSetup.from_config(
            self.cfg,
            stream=stream,
            control=control,
            token=self.token,
            known_points=self.known_points,
            version=self.version,
        )
        run_dir = os.environ.get("RUNTIME_DIRECTORY", "").split(":")[0] or None
        fd, path = tempfile.mkstemp(prefix="insd-web-", suffix=".json", dir=run_dir)
        with os.fdopen(fd, "w") as f:  # mkstemp: mode 0600
            json.dump(setup.to_dict(), f)
        self._setup_path = path
        self._spawn()
        if self.generated:
            log.info(
                "web page on %s (token generated for this run: set [web] token to keep one)",
                self.url,
            )
        elif self.token:
            log.info(
                "web page on %s?token=... (the token of [web] token)",
                page_url(self.web.address, self.port),
            )
        else:
            log.info("web page on %s", self.url)

    def _spawn(self) -> None:
        if self.proc is not None and self.proc.stdin is not None:
            self.proc.stdin.close()  # the one before, gone
        fd = self.sock.fileno()
        self._started_at = time.monotonic()
        self._restart_at = None
        try:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "daq.web.server",
                    "--setup",
                    self._setup_path,
                    "--fd",
                    str(fd),
                    "--nice",
                    str(NICE),
                ],
                stdin=subprocess.PIPE,
                pass_fds=(fd,),
                start_new_session=True,
                close_fds=True,
                # a real-time daemon's child would inherit its policy: the page is not
                preexec_fn=realtime.child_preexec(),
            )
        except OSError as e:  # the survey goes on without its page
            log.error(
                "cannot start the web page's server: %s; trying again in %.0f s",
                e.strerror or e,
                self._delay,
            )
            self._restart_at = self._started_at + self._delay
            self._delay = min(BACKOFF[1], 2 * self._delay)

    def poll(self, now: float | None = None) -> None:
        """Restart the process if it died (call about once a second)."""
        now = time.monotonic() if now is None else now
        if self._restart_at is not None:
            if now >= self._restart_at:
                self.restarts += 1
                self._spawn()
            return
        if self.proc is None:
            return
        code = self.proc.poll()
        if code is None:
            return
        if now - self._started_at > 60.0:
            self._delay = BACKOFF[0]
        log.warning(
            "the web page's server exited (status %s); restarting in %.0f s", code, self._delay
        )
        self._restart_at = now + self._delay
        self._delay = min(BACKOFF[1], 2 * self._delay)

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None and self.proc.poll() is None else None

    def stop(self) -> None:
        """Ask the process to stop (SIGTERM), without waiting; no more restarts."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
        self._restart_at = None

    def close(self, timeout: float = 1.0) -> None:
        """Stop the process (SIGTERM, then SIGKILL after ``timeout`` s), close the socket."""
        p, self.proc = self.proc, None
        if p is not None:
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
            if p.stdin is not None:
                p.stdin.close()
        if self.sock is not None:
            self.sock.close()
            self.sock = None
        if self._setup_path:
            try:
                os.unlink(self._setup_path)
            except OSError:
                pass
            self._setup_path = None
