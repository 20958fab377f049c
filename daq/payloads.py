"""The stream's messages: pydantic models, one per topic.

Every message on the PUB socket is two frames ``[topic, JSON]``. Every payload has
``schema`` (``"insd.<topic>/<version>"``, the topic's version in :data:`VERSIONS`,
bumped when its fields change; fields are only ever added, old ones kept) and
``seq`` (per topic, +1 per message since the daemon started: a gap tells a
subscriber it lost messages). The JSON Schemas are exported to ``schemas/`` by
:func:`export_schemas` (``python -m daq.payloads schemas``) for downstream apps.

Frames and units: fixed frame X magnetic north, Y west, Z up (m), so
``northing = x``, ``westing = y``, ``easting = -y``, ``elevation = z``;
velocities m/s; angles degrees (heading clockwise from magnetic north);
``t`` is the board timebase (sample counter / rate, s); ``host_time`` the host's
CLOCK_MONOTONIC at receipt of the sample's read (s); ``utc`` the sample's own instant as
Unix time: its counter mapped to the host clock by the clock fit, so one per sample,
evenly spaced. Geodetic coordinates are WGS84 (deg) with the ellipsoidal height (m).

Versions: ``insd.pos/2`` added ``lat``, ``lon``, ``h``, ``grid_easting``,
``grid_northing`` and made ``utc`` per sample (``insd.pos/1`` had the receipt time).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Literal

import pydantic_core
from pydantic import BaseModel, ConfigDict, Field

TOPICS = ("pos", "seg", "event", "status")
#: each topic's schema version
VERSIONS = {"pos": 2, "seg": 1, "event": 1, "status": 1}


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid", populate_by_name=True)
    schema_: str = Field(alias="schema", description="insd.<topic>/<version>")
    seq: int = Field(ge=0, description="per-topic message counter since the daemon started")

    def to_json(self) -> bytes:
        return self.model_dump_json(by_alias=True).encode()


class PosMsg(_Msg):
    """One navigation state (topic ``pos``), at ``stream.pos_rate_hz``."""

    schema_: Literal["insd.pos/2"] = Field("insd.pos/2", alias="schema")  # POS_SCHEMA
    survey: str = Field(description="survey id (its recording directory's name)")
    t: float = Field(description="board time, s (sample counter / rate)")
    counter: int = Field(description="board sample counter (widened)")
    host_time: float = Field(description="host CLOCK_MONOTONIC at receipt of its read, s")
    utc: float = Field(
        description="the sample's own time, Unix s: its counter mapped to "
        "UTC by the clock fit (one per sample)"
    )
    x: float = Field(description="fixed frame X (magnetic north), m")
    y: float = Field(description="fixed frame Y (west), m")
    z: float = Field(description="fixed frame Z (up), m")
    northing: float = Field(description="= x, m")
    westing: float = Field(description="= y, m")
    easting: float = Field(description="= -y, m")
    elevation: float = Field(description="= z, m")
    lat: float | None = Field(
        None,
        description="WGS84 latitude, deg (null: no origin on the "
        "Earth, navigation.origin.longitude unset)",
    )
    lon: float | None = Field(None, description="WGS84 longitude, deg east (null: no origin)")
    h: float | None = Field(
        None, description="height above the WGS84 ellipsoid, m (null: no origin)"
    )
    grid_easting: float | None = Field(
        None, description="easting in navigation.origin.grid, the grid's unit (null: no grid)"
    )
    grid_northing: float | None = Field(
        None, description="northing in navigation.origin.grid (null: no grid)"
    )
    vx: float = Field(description="m/s, fixed frame")
    vy: float = Field(description="m/s")
    vz: float = Field(description="m/s")
    roll: float = Field(description="deg")
    pitch: float = Field(description="deg")
    heading: float = Field(description="deg clockwise from magnetic north, [0, 360)")
    segment: int = Field(description="0 while aligning, n in segment n and the stop after it")
    phase: Literal["align", "moving", "stopped"]
    moving: bool
    valid: bool = Field(description="False after a gap while moving, until the next stop")
    flags: int = Field(description="ins.strapdown FLAG_* bits of the sample")
    sigma_h: float | None = Field(
        None, description="1-sigma horizontal uncertainty, m (strategy smoother; else null)"
    )
    sigma_v: float | None = Field(
        None, description="1-sigma vertical uncertainty, m (strategy smoother; else null)"
    )


class SegMsg(_Msg):
    """The ZUPT-corrected trajectory of a segment, at its stop (topic ``seg``)."""

    schema_: Literal["insd.seg/1"] = Field("insd.seg/1", alias="schema")
    survey: str
    index: int
    t_go: float
    t_stop: float
    v_drift: list[float] = Field(description="velocity removed at the stop, m/s (X, Y, Z)")
    bias: list[float] = Field(description="sensor biases used: ax ay az (m/s^2) gx gy gz (rad/s)")
    valid: bool
    decimation: int = Field(description="every k-th sample of the segment is listed")
    t: list[float]
    pos: list[list[float]] = Field(description="(x, y, z) per listed sample, m")
    end: list[float] = Field(description="corrected position at the stop, m")


class EventMsg(_Msg):
    """A stop or go mark (accepted or rejected), or an incident (topic ``event``)."""

    schema_: Literal["insd.event/1"] = Field("insd.event/1", alias="schema")
    survey: str
    kind: str = Field(
        description="stop | go | survey-start | survey-end | gap | overflow | device "
        "| board-restart | relevel | known-point | same-as | problem | recording | gnss"
    )
    t: float | None = Field(None, description="board time of the event, s")
    source: str = Field("daemon", description="din (board input) | gpio | software | daemon | gnss")
    accepted: bool = True
    detail: str = ""


class GnssStatus(BaseModel):
    """The GNSS part of ``status`` (``[gnss]`` source configured)."""

    model_config = ConfigDict(extra="allow")
    source: str = Field(description="gpsd | nmea")
    state: str = Field(description="connecting | connected | lost (the source's link)")
    error: str = Field("", description="why the source is not connected ('' if it is)")
    mode: int | None = Field(None, description="the latest report's fix mode: 1 none, 2 2-D, 3 3-D")
    status: int | None = Field(
        None,
        description="gpsd's status of it: 1 gps, 2 dgps, 3 RTK "
        "fixed, 4 RTK float, 5 dead reckoning, ...",
    )
    quality: str | None = Field(None, description="the latest fix's status by name")
    satellites: int | None = Field(None, description="satellites used (-1: not reported)")
    age: float | None = Field(None, description="s from the latest fix's UTC to now")
    sigma_h: float | None = Field(None, description="the latest fix's 1-sigma horizontal, m")
    sigma_v: float | None = Field(None, description="its 1-sigma vertical, m")
    fixes: int = Field(0, description="fixes this survey")
    used: int = Field(0, description="fixes the filter took")
    gated: int = Field(0, description="fixes the innovation gate refused")
    not_used: int = Field(0, description="fixes this strategy takes none of")
    dropped_late: int = Field(0, description="older than gnss.latency_budget on arrival")
    dropped_ahead: int = Field(0, description="ahead of the host's clock by more than it")
    dropped_early: int = Field(0, description="before the survey's first sample")
    pending: int = Field(0, description="fixes ahead of the samples, waiting for them")
    lost: bool = Field(False, description="no fix for gnss.lost_after s")


class StatusMsg(_Msg):
    """Once a second (topic ``status``)."""

    schema_: Literal["insd.status/1"] = Field("insd.status/1", alias="schema")
    survey: str
    uptime: float = Field(description="s since the daemon started")
    device: str = Field(description="opening | streaming | silent | lost | closed")
    sample_rate: float = Field(description="frames per second over the last interval")
    frames: int
    crc_errors: int
    invalid_bytes: int
    gaps: int = Field(description="counter gaps seen by the source")
    lost_frames: int
    reconnects: int
    ring_fill: float = Field(description="0..1")
    ring_overflows: int = Field(description="frames lost because the ring was full")
    pub_drops: int = Field(description="messages the PUB socket could not queue")
    phase: str
    segment: int
    valid: bool
    position: list[float] = Field(description="latest x, y, z, m")
    marks: int
    marks_rejected: int
    recording: str | None = Field(
        description="the survey's recording directory; None if it "
        "is not recorded (recording_error says why)"
    )
    recording_error: str = Field(
        "",
        description="why the survey is not, or no longer, recorded ('' while it is, or "
        "with recording off)",
    )
    disk_free_mb: float | None = Field(
        None, description="free space on the recording's filesystem, MB"
    )
    unconfirmed_frames: int = Field(
        0, description="frames dropped: their counter jumped and the next ones disagreed"
    )
    din_mismatch: int = Field(
        0, description="CAN samples whose two frames disagreed on din (the DBC's din frame won)"
    )
    counter_resets: int = Field(0, description="board restarts (its counter went back)")
    reset_gap_frames: int = Field(
        0, description="samples of downtime across those restarts, kept as gaps"
    )
    device_error: str = Field(
        "", description="why the device is not delivering (which port, and why); '' if it is"
    )
    gnss: GnssStatus | None = Field(None, description="GNSS ([gnss] source), or null")


POS_SCHEMA = "insd.pos/2"


class Fields:
    """A message built on the daemon's hot path (``pos``: 50 to 500 a second) as a
    plain dict of its model's fields, by alias, in the model's order and of its types:
    no model is built or validated (PosMsg's construction and dump take about 24 us, this
    dict's dump 3 us). ``to_json`` runs pydantic's own serializer with the models'
    NaN-as-null, so the bytes are the model's (tests/test_daq_payloads.py holds them
    to it); ``msg.x`` reads a field as on the model."""

    __slots__ = ("data",)

    def __init__(self, data: dict):
        self.data = data

    def __getattr__(self, name: str):
        try:
            return self.data[name]
        except KeyError:
            raise AttributeError(name) from None

    def to_json(self) -> bytes:
        return pydantic_core.to_json(self.data, inf_nan_mode="null")


MODELS: dict[str, type[_Msg]] = {
    "pos": PosMsg,
    "seg": SegMsg,
    "event": EventMsg,
    "status": StatusMsg,
}


def parse(topic: str | bytes, data: bytes | str) -> _Msg:
    """Validate a received message against its model."""
    if isinstance(topic, bytes):
        topic = topic.decode()
    return MODELS[topic].model_validate_json(data)


def json_schemas() -> dict[str, dict]:
    return {t: m.model_json_schema(by_alias=True) for t, m in MODELS.items()}


def export_schemas(directory: str | Path) -> list[Path]:
    """Write ``<topic>.schema.json`` for every topic; returns the paths."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    out = []
    for topic, sch in json_schemas().items():
        sch = {"$id": f"insd.{topic}/{VERSIONS[topic]}", **sch}
        p = d / f"{topic}.schema.json"
        p.write_text(json.dumps(sch, indent=2, sort_keys=True) + "\n")
        out.append(p)
    return out


if __name__ == "__main__":  # python -m daq.payloads schemas [DIR]
    if len(sys.argv) >= 2 and sys.argv[1] == "schemas":
        target = sys.argv[2] if len(sys.argv) > 2 else "schemas"
        for p in export_schemas(target):
            print(p)
