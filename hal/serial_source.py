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
from hal.source import Source, describe_open_error

READ_MAX = 65536  # bytes per read: the tty's buffer (4 KiB) and more


class SerialSource(Source):
    """Binary protocol v1 on a serial port (``kind = "serial"``)."""

    kind = "serial"
    Config = SerialSourceConfig
    open_errors = (serial.SerialException, OSError, ValueError)

    def __init__(self, config: SerialSourceConfig):
        super().__init__(config)
        self.decoder = self._make_decoder()

    def _make_decoder(self):
        return BinaryDecoder(self.nch, self._health, self.rate_hz)

    def _where(self) -> str:
        return f"serial port {self.config.port}"

    def _why(self, e: BaseException) -> str:
        return describe_open_error(self.config.port, e)

    def _connect(self) -> serial.Serial:
        c = self.config
        return serial.Serial(
            c.port, baudrate=c.baud, timeout=0, exclusive=c.exclusive, write_timeout=1.0
        )

    def _disconnect(self, port: serial.Serial) -> None:
        port.close()

    def _dropped(self) -> None:
        self.decoder.reset()  # a partial frame of the port that went away

    def _receive(self, timeout: float) -> FrameBlock:
        try:
            fd = self._device.fileno()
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
                    "disconnected or multiple access on port?)"
                )
        except BlockingIOError:  # readiness gone by the read: nothing yet
            return FrameBlock.empty(0, self.nch)
        except (serial.SerialException, OSError, TypeError, ValueError) as e:
            # TypeError: pyserial on a closed fd; all mean "the device went away".
            self._lost(e, timeout)
            return FrameBlock.empty(0, self.nch)
        return self.decoder.feed(data, now)


class AsciiSerialSource(SerialSource):
    """``$IMU`` text lines on a serial port (``kind = "serial-ascii"``)."""

    kind = "serial-ascii"
    Config = AsciiSerialSourceConfig

    def _make_decoder(self):
        return AsciiDecoder(self.nch, self._health, self.rate_hz)
