"""The adapter side of SLCAN (Lawicel ASCII) on a pty: what a USB-CAN dongle does.

Used by the fake board and the tests: it answers the host's configuration
commands (``S6\\r`` bitrate, ``O\\r`` open, ``C\\r`` close, ``V\\r`` version) and
sends received CAN frames as ``t<id:3 hex><dlc><data hex>\\r`` (``T`` + 8 hex digits
for extended ids).
"""

from __future__ import annotations

import threading

from hal.pty import PtyPair


def slcan_frame(arbitration_id: int, data: bytes, extended: bool = False) -> bytes:
    """One frame in SLCAN ASCII."""
    if extended:
        head = b"T%08X" % arbitration_id
    else:
        head = b"t%03X" % arbitration_id
    return head + b"%d" % len(data) + data.hex().upper().encode() + b"\r"


class SlcanAdapter:
    """Answers SLCAN commands on ``pty`` from a background thread."""

    def __init__(self, pty: PtyPair):
        self.pty = pty
        self.is_open = threading.Event()
        self.commands: list[bytes] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, daemon=True, name="slcan-adapter")
        self._thread.start()

    def _serve(self) -> None:
        buf = b""
        while not self._stop.is_set():
            if self.pty.master_fd < 0:
                self._stop.wait(0.01)
                continue
            buf += self.pty.read(timeout=0.02)
            while b"\r" in buf:
                cmd, buf = buf.split(b"\r", 1)
                self.commands.append(cmd)
                if cmd.startswith(b"O") or cmd.startswith(b"L"):
                    self.is_open.set()
                elif cmd.startswith(b"C"):
                    self.is_open.clear()
                if cmd.startswith(b"V"):
                    self.pty.write(b"V1013\r")
                elif cmd.startswith(b"N"):
                    self.pty.write(b"NINSD\r")
                elif cmd[:1] in (b"t", b"T"):
                    self.pty.write(b"z\r" if cmd[:1] == b"t" else b"Z\r")
                else:
                    self.pty.write(b"\r")

    def send(self, frames, timeout: float = 1.0) -> int:
        """Put ``(arbitration_id, data)`` frames on the line, waiting up to ``timeout`` s
        at a time for the host to read; returns bytes written."""
        return self.pty.write(b"".join(slcan_frame(i, d) for i, d in frames), timeout)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(1.0)
