"""Serial ADC boards over pyserial: binary protocol v1 and the ASCII line protocol.

Waits for the port with ``select`` (the port itself is non-blocking, so no
per-read ``tcsetattr``), reads whatever it has, stamps it with ``time.monotonic()``
right after the read returned and hands it to the streaming decoder. A vanished
device (USB unplugged) is counted in ``read_errors`` and reopened every
``reconnect_s`` by path, which is why
``/dev/serial/by-id/...`` paths are preferred: they survive renumbering. Why it does
not open (no such device, busy, permission denied, ...) is in the ``SourceError`` of
``open`` and, for every failed reopen, in ``last_error``.
"""

from __future__ import annotations

import os
import select
import time

import serial

from hal.config import AsciiSerialSourceConfig, SerialSourceConfig
from hal.frames import FrameBlock
from hal.protocol_ascii import AsciiDecoder
from hal.protocol_binary import BinaryDecoder
from hal.source import Source, SourceError, describe_open_error

READ_MAX = 65536  # bytes per read: the tty's buffer (4 KiB) and more


class SerialSource(Source):
    """Binary protocol v1 on a serial port (``kind = "serial"``)."""

    kind = "serial"
    Config = SerialSourceConfig

    def __init__(self, config: SerialSourceConfig):
        super().__init__(config)
        self.decoder = self._make_decoder()
        self._port: serial.Serial | None = None
        self._closed = True
        self._next_retry = 0.0

    def _make_decoder(self):
        return BinaryDecoder(self.nch, self._health, self.rate_hz)

    def _connect(self) -> serial.Serial:
        c = self.config
        return serial.Serial(
            c.port, baudrate=c.baud, timeout=0, exclusive=c.exclusive, write_timeout=1.0
        )

    def _open_failed(self, e: Exception) -> str:
        self.last_error = (
            f"cannot open serial port {self.config.port}: "
            f"{describe_open_error(self.config.port, e)}"
        )
        return self.last_error

    def open(self) -> None:
        if self._port is not None:
            return
        try:
            self._port = self._connect()
        except (serial.SerialException, OSError, ValueError) as e:
            raise SourceError(self._open_failed(e)) from e
        self._closed = False
        self.last_error = ""

    def _poll(self, timeout: float) -> FrameBlock:
        if self._closed:
            return FrameBlock.empty(0, self.nch)
        if self._port is None:
            self._reconnect(timeout)
            if self._port is None:
                return FrameBlock.empty(0, self.nch)
        port = self._port
        try:
            fd = port.fileno()
            ready, _, _ = select.select([fd], [], [], max(timeout, 0.0))
            if not ready:
                return FrameBlock.empty(0, self.nch)
            # what waits, in one read of the non-blocking fd: pyserial's read would ask
            # the size (an ioctl) and select again first, 60 us a read of the 20 a second
            data = os.read(fd, READ_MAX)
            now = time.monotonic()
            if not data:  # readable with nothing to read: a hang-up (pyserial's words)
                raise serial.SerialException(
                    "device reports readiness to read but returned no data (device "
                    "disconnected or multiple access on port?)")  # fmt: skip
        except BlockingIOError:  # readiness gone by the read: nothing yet
            return FrameBlock.empty(0, self.nch)
        except (serial.SerialException, OSError, TypeError, ValueError) as e:
            # TypeError: pyserial on a closed fd; all mean "the device went away".
            self._health.read_errors += 1
            self.last_error = f"serial port {self.config.port} lost: {e}"
            self._drop_port()
            return FrameBlock.empty(0, self.nch)
        if not data:
            return FrameBlock.empty(0, self.nch)
        return self.decoder.feed(data, now)

    def _drop_port(self) -> None:
        try:
            if self._port is not None:
                self._port.close()
        except Exception:  # noqa: BLE001 - closing a dead port may fail any way it likes
            pass
        self._port = None
        self._next_retry = time.monotonic() + self.config.reconnect_s
        self.decoder.reset()

    def _reconnect(self, timeout: float) -> None:
        wait = self._next_retry - time.monotonic()
        if wait > 0:
            time.sleep(min(wait, timeout))
            if time.monotonic() < self._next_retry:
                return
        try:
            self._port = self._connect()
            self._health.reconnects += 1
            self.last_error = ""
        except (serial.SerialException, OSError, ValueError) as e:
            self._open_failed(e)  # the reason of every failed reopen, in last_error
            self._next_retry = time.monotonic() + self.config.reconnect_s

    def close(self) -> None:
        self._closed = True
        if self._port is not None:
            try:
                self._port.close()
            finally:
                self._port = None


class AsciiSerialSource(SerialSource):
    """``$IMU`` text lines on a serial port (``kind = "serial-ascii"``)."""

    kind = "serial-ascii"
    Config = AsciiSerialSourceConfig

    def _make_decoder(self):
        return AsciiDecoder(self.nch, self._health, self.rate_hz)
