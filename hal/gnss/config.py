"""The ``[gnss]`` section of the daemon's configuration: where fixes come from and what
the navigator is told about them.

::

    [gnss]
    source = "gpsd"               # none | gpsd | nmea
    gpsd = "127.0.0.1:2947"       # gpsd's JSON socket, HOST:PORT
    device = "/dev/ttyACM0"       # which of gpsd's receivers (TPV "device"); none: any
    lever_arm = [0.30, 0.0, 1.20] # the antenna in the body frame, m (x fwd, y left, z up)
    sigma_floor = 0.01            # m: no fix is taken as better than this
    latency_budget = 1.0          # s: a fix older than this when it arrives is dropped
    gate_chi2 = 16.27             # the filter's innovation gate (chi-square, 3 dof)

``source = "nmea"`` reads a receiver on a serial ``port`` at ``baud`` itself.
"""

from __future__ import annotations

import re
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

DEFAULT_GPSD = "127.0.0.1:2947"


def parse_hostport(text: str, field: str = "gnss.gpsd") -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:2947`` for IPv6) -> (host, port); ValueError naming
    ``field`` otherwise."""
    m = re.fullmatch(r"(\[[^\]]+\]|[^:/\[\]]+):(\d{1,5})", text.strip())
    if not m or not 0 < int(m.group(2)) <= 65535:
        raise ValueError(f"{field}: {text!r} is not HOST:PORT (port 1..65535)")
    return m.group(1).strip("[]"), int(m.group(2))


class GnssConfig(BaseModel):
    """``[gnss]``: the GNSS source and the aiding's settings (see the module doc)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    source: Literal["none", "gpsd", "nmea"] = Field(
        "none",
        description="none, gpsd (its JSON socket) or nmea (a receiver on a serial "
        "port, read by insd)",
    )
    gpsd: str = Field(DEFAULT_GPSD, description="gpsd's address, HOST:PORT")
    device: str | None = Field(
        None,
        description="source gpsd: the receiver whose reports are used (gpsd's TPV "
        "'device', e.g. /dev/ttyACM0); none: any receiver gpsd has except insd's own NMEA",
    )
    port: str | None = Field(None, description="source nmea: the receiver's serial port")
    baud: int = Field(9600, ge=1200, le=4_000_000, description="source nmea: line rate")
    lever_arm: tuple[float, float, float] = Field(
        (0.0, 0.0, 0.0),
        description="the antenna's phase centre from the IMU in the body "
        "frame, m (x forward, y left, z up)",
    )
    sigma_floor: float = Field(
        0.01, gt=0, le=100.0, description="m: the least 1-sigma a fix is taken at"
    )
    latency_budget: float = Field(
        1.0,
        gt=0,
        le=60.0,
        description="s: a fix older than this when it arrives (its UTC "
        "against the host's) is dropped and counted; as far ahead means the clocks disagree",
    )
    gate_chi2: float = Field(
        16.27,
        gt=0,
        description="the filter's innovation gate on a position update, "
        "chi-square with 3 degrees of freedom (16.27: p = 0.001)",
    )
    lost_after: float = Field(
        3.0, gt=0, le=600.0, description="s of board time without a fix used: GNSS lost"
    )

    @field_validator("gpsd")
    @classmethod
    def _address(cls, v):
        parse_hostport(v, "address")
        return v

    @model_validator(mode="after")
    def _fields_of_the_source(self):
        src = self.source
        if src == "nmea" and not self.port:
            raise ValueError("port: source 'nmea' reads a serial port: give gnss.port")
        if src != "nmea" and self.port is not None:
            raise ValueError(f"port: only for source 'nmea' (source is '{src}')")
        if src == "nmea" and self.device is not None:
            raise ValueError("device: for source 'gpsd' (with 'nmea' the port is the device)")
        return self

    @property
    def address(self) -> tuple[str, int]:
        return parse_hostport(self.gpsd)


def same_path(a: str | None, b: str | None) -> bool:
    """Whether two device paths name one device: equal, or the same file once symlinks
    are followed (insd's NMEA pty is a symlink to /dev/pts/N; gpsd names a device by
    the path it was given)."""
    if not a or not b:
        return False
    import os

    return a == b or os.path.realpath(a) == os.path.realpath(b)


_LOOPBACK = {"127.0.0.1", "localhost", "::1", "0.0.0.0", "::", "ip6-localhost"}


def same_tcp(a: tuple[str, int], b: tuple[str, int]) -> bool:
    """Whether two (host, port) are one listener on this machine: the same port and the
    same host, loopback's names (and the any-address a server binds) taken as one."""
    (ha, pa), (hb, pb) = a, b
    if pa != pb:
        return False
    ha, hb = ha.lower().strip("[]"), hb.lower().strip("[]")
    return (
        ha == hb
        or (ha in _LOOPBACK or ha.startswith("127."))
        and (hb in _LOOPBACK or hb.startswith("127."))
    )


def device_endpoint(device: str) -> tuple[str, int] | None:
    """gpsd's name of a network device (``tcp://HOST:PORT``) -> (host, port); None for a
    path."""
    if not device.startswith("tcp://"):
        return None
    try:
        return parse_hostport(device[6:])
    except ValueError:
        return None


class OwnDevices:
    """insd's own NMEA output as gpsd may name it: the pty (its symlink, or the
    /dev/pts/N behind it) and the TCP endpoint (``tcp://HOST:PORT``). Called with a
    device's name: True when it is insd's own (its reports are never fixes)."""

    def __init__(self, pty: str | None = None, endpoint: tuple[str, int] | None = None):
        self.pty, self.endpoint = pty, endpoint
        self._cache: dict[str, bool] = {}

    def __call__(self, device: str) -> bool:
        hit = self._cache.get(device)
        if hit is None:
            ep = device_endpoint(device)
            hit = (
                ep is not None
                and self.endpoint is not None
                and same_tcp(ep, self.endpoint)
                or ep is None
                and same_path(device, self.pty)
            )
            self._cache[device] = hit
        return hit
