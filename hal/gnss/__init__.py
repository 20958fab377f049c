"""GNSS fixes for the navigator: gpsd's JSON socket (``hal.gnss.gpsd``) or a receiver's
NMEA on a serial port (``hal.gnss.nmea``), each fix a plain record (``hal.gnss.fix``);
the ``[gnss]`` section of the configuration (``hal.gnss.config``).

:func:`open_gnss` gives the source a config asks for, started in its own thread; the
daemon takes its fixes from the loop (``take()``, never blocking).
"""

from __future__ import annotations

from collections.abc import Callable

from hal.gnss.config import GnssConfig
from hal.gnss.fix import GnssFix

__all__ = ["GnssConfig", "GnssFix", "open_gnss"]


def open_gnss(
    cfg: GnssConfig,
    ignore: Callable[[str], bool] | None = None,
    backoff: tuple[float, float] = (0.5, 8.0),
):
    """The running source of ``cfg`` (a :class:`hal.gnss.gpsd.GnssThread`), or None for
    ``source = "none"``. ``ignore(device)``: True for insd's own NMEA device;
    ``backoff``: the first and longest wait before reconnecting, s."""
    if cfg.source == "gpsd":
        from hal.gnss.gpsd import GpsdClient

        host, port = cfg.address
        return GpsdClient(host, port, cfg.device, ignore, backoff).start()
    if cfg.source == "nmea":
        from hal.gnss.nmea import NmeaSerialReader

        return NmeaSerialReader(cfg.port, cfg.baud, backoff).start()
    return None
