"""A pseudo-terminal pair standing in for a USB serial adapter.

The master side is "the board": it writes wire bytes (and reads what the host
sends, for SLCAN). The slave side is a real tty path that pyserial opens exactly
like ``/dev/ttyUSB0``. An optional stable symlink plays the ``/dev/serial/by-id``
link, so a board can vanish (master closed, link removed) and come back on a new
pty behind the same path, as a replugged USB device does.
"""

from __future__ import annotations

import os
import select
import termios
import tty


class PtyPair:
    """``master_fd`` (board side) and ``path`` (host side, or the symlink)."""

    def __init__(self, link: str | None = None):
        self.link = link
        self.master_fd = -1
        self.slave_name = ""
        self._slave_fd = -1
        self._make()

    def _make(self) -> None:
        self.master_fd, self._slave_fd = os.openpty()
        # a blocking write to a full pty waits for the host to read, forever if the
        # host is the same thread: non-blocking, ``write`` waits in select with a timeout
        os.set_blocking(self.master_fd, False)
        tty.setraw(self._slave_fd, termios.TCSANOW)
        self.slave_name = os.ttyname(self._slave_fd)
        if self.link:
            tmp = self.link + ".tmp"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, self.link)

    @property
    def path(self) -> str:
        """The path the host opens."""
        return self.link or self.slave_name

    def write(self, data: bytes, timeout: float = 1.0) -> int:
        """Write all of ``data`` to the master (waits while the tty buffer is full).
        Returns the bytes written (fewer if the host stopped reading)."""
        view, done = memoryview(data), 0
        while done < len(data):
            fd = self.master_fd
            if fd < 0:  # unplugged meanwhile (another thread)
                break
            try:
                _, w, _ = select.select([], [fd], [], timeout)
                if not w:
                    break
                done += os.write(fd, view[done:])
            except BlockingIOError:
                continue
            except (OSError, ValueError):
                break
        return done

    def read(self, timeout: float = 0.0, n: int = 4096) -> bytes:
        """What the host wrote to the slave, waiting up to ``timeout`` s."""
        fd = self.master_fd
        if fd < 0:
            return b""
        try:
            r, _, _ = select.select([fd], [], [], timeout)
            return os.read(fd, n) if r else b""
        except (OSError, ValueError):
            return b""

    def vanish(self) -> None:
        """Unplug: close both ends and remove the link; the host's reads fail."""
        for fd in (self.master_fd, self._slave_fd):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master_fd = self._slave_fd = -1
        if self.link and os.path.lexists(self.link):
            os.unlink(self.link)

    def reappear(self) -> None:
        """Plug back in: a new pty behind the same link."""
        self._make()

    def close(self) -> None:
        self.vanish()

    def __enter__(self) -> PtyPair:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
