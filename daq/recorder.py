"""Recording of a survey: one directory, an append-only record stream and snapshots.

Layout of ``<root>/<survey id>/``::

    stream.rec    append-only records, in the order the navigator saw them
    config.json   the daemon config and the full calibration, as used
    meta.json     survey id, start (UTC and monotonic), rate, channels, first seq;
                  rewritten (atomically) at the end with the totals

``stream.rec`` starts with the 8 bytes ``INSDREC1``; then records, each a 12-byte
header ``<2s B B I I``: magic ``b"\\xa5R"``, type, 0, payload length, CRC-32 of the
payload; then the payload:

- ``FRAMES`` (1): ``<I I`` n, nch, then counter int64[n], host_time float64[n]
  (CLOCK_MONOTONIC, s), counts int32[n*nch], din uint16[n] (little-endian). The
  frames exactly as the navigator consumed them.
- ``MARK`` (2): JSON ``{kind, t, source, position}``: a software mark handed to the
  navigator after ``position`` frames of this survey (board-input marks are in the
  frames' ``din`` and are re-derived). Replay hands it over at the same point.
- ``EVENT`` (3): JSON incidents (gap, overflow, device state, relevel).
- ``END`` (4): JSON totals, written by a clean close.

Writes are buffered, flushed at least every ``fsync_interval`` s and fsynced right
after by a helper thread (so a slow card never stalls the navigator loop).
A recording cut off mid-record (power loss) reads up to its last whole record;
:class:`Recording` says so in ``truncated`` and warns.
"""

from __future__ import annotations

import json
import os
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hal.frames import FrameBlock

FILE_MAGIC = b"INSDREC1"
REC_MAGIC = b"\xa5R"
HEADER = struct.Struct("<2sBBII")
FRAMES, MARK, EVENT, END = 1, 2, 3, 4
TYPE_NAMES = {FRAMES: "frames", MARK: "mark", EVENT: "event", END: "end"}


class RecordingWarning(UserWarning):
    """A recording that ends in a partial or corrupt record."""


def survey_id(now: float | None = None, lap: int | None = None) -> str:
    """``YYYYmmddTHHMMSSZ`` (UTC) plus ``-lapN`` for fake-board laps."""
    s = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime(now if now is not None else time.time()))
    return f"{s}-lap{lap}" if lap is not None else s


def _atomic_json(path: Path, obj) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=2, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class Recorder:
    """Writes one survey's directory (see the module docstring)."""

    def __init__(
        self,
        directory: str | Path,
        meta: dict,
        config: dict,
        fsync_interval: float = 1.0,
    ):
        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=False)
        self.meta = dict(meta)
        _atomic_json(self.dir / "config.json", config)
        _atomic_json(self.dir / "meta.json", self.meta)
        self._f = open(self.dir / "stream.rec", "ab", buffering=1 << 16)  # noqa: SIM115
        self._f.write(FILE_MAGIC)
        self.fsync_interval = fsync_interval
        self._last_sync = time.monotonic()
        self.frames = 0
        self.records = 0
        self.bytes = len(FILE_MAGIC)
        self.syncs = 0
        self.closed = False
        self._sync()
        # fsync can take tens of ms on an SD card: a helper thread does it, so the
        # navigator loop only pays for the flush (a write of about a second of frames)
        self._want_sync = threading.Event()
        self._syncer = threading.Thread(target=self._sync_loop, name="fsync", daemon=True)
        self._syncer.start()

    def _sync_loop(self) -> None:
        while True:
            self._want_sync.wait()
            self._want_sync.clear()
            if self.closed:
                return
            try:
                os.fsync(self._fd)
                self.syncs += 1
            except OSError:
                return

    def _write(self, rtype: int, payload: bytes) -> None:
        self._f.write(HEADER.pack(REC_MAGIC, rtype, 0, len(payload), zlib.crc32(payload)))
        self._f.write(payload)
        self.records += 1
        self.bytes += HEADER.size + len(payload)

    def frames_block(self, blk: FrameBlock) -> None:
        n = len(blk)
        if n == 0:
            return
        payload = b"".join(
            (
                struct.pack("<II", n, blk.nch),
                np.ascontiguousarray(blk.counter, "<i8").tobytes(),
                np.ascontiguousarray(blk.host_time, "<f8").tobytes(),
                np.ascontiguousarray(blk.counts, "<i4").tobytes(),
                np.ascontiguousarray(blk.din, "<u2").tobytes(),
            )
        )
        self._write(FRAMES, payload)
        self.frames += n

    def mark(self, kind: str, t: float, source: str, position: int) -> None:
        self._json(MARK, {"kind": kind, "t": t, "source": source, "position": position})

    def event(self, **fields) -> None:
        self._json(EVENT, {"position": self.frames, **fields})

    def _json(self, rtype: int, obj: dict) -> None:
        self._write(rtype, json.dumps(obj, sort_keys=True).encode())

    def tick(self, now: float | None = None) -> None:
        """Flush, and have it fsynced, if ``fsync_interval`` has passed (call often)."""
        now = time.monotonic() if now is None else now
        if now - self._last_sync >= self.fsync_interval:
            self._f.flush()
            self._last_sync = now
            self._want_sync.set()

    def _sync(self, now: float | None = None) -> None:
        self._f.flush()
        self._fd = self._f.fileno()
        os.fsync(self._fd)
        self._last_sync = time.monotonic() if now is None else now
        self.syncs += 1

    def close(self, **totals) -> None:
        if self.closed:
            return
        self._json(END, {"frames": self.frames, **totals})
        self._sync()
        self.closed = True
        self._want_sync.set()
        self._syncer.join(1.0)
        self._f.close()
        self.meta.update(
            {"ended_utc": time.time(), "frames": self.frames, "complete": True, **totals}
        )
        _atomic_json(self.dir / "meta.json", self.meta)


@dataclass
class Record:
    type: int
    frames: FrameBlock | None = None
    data: dict = field(default_factory=dict)

    @property
    def name(self) -> str:
        return TYPE_NAMES.get(self.type, str(self.type))


def _decode(rtype: int, payload: bytes) -> Record:
    if rtype == FRAMES:
        n, nch = struct.unpack_from("<II", payload)
        o = 8
        counter = np.frombuffer(payload, "<i8", n, o).astype(np.int64)
        o += 8 * n
        host = np.frombuffer(payload, "<f8", n, o).astype(np.float64)
        o += 8 * n
        counts = np.frombuffer(payload, "<i4", n * nch, o).astype(np.int32).reshape(n, nch)
        o += 4 * n * nch
        din = np.frombuffer(payload, "<u2", n, o).astype(np.uint16)
        return Record(FRAMES, FrameBlock(counter, host, counts, din))
    return Record(rtype, data=json.loads(payload))


def read_records(path: str | Path) -> tuple[list[Record], str | None]:
    """All whole records of a ``stream.rec`` and, if it was cut off, why."""
    data = Path(path).read_bytes()
    if data[: len(FILE_MAGIC)] != FILE_MAGIC:
        if len(data) < len(FILE_MAGIC) and FILE_MAGIC.startswith(data):
            return [], "empty recording (cut off in the file header)"
        raise ValueError(f"{path}: not an insd recording")
    out: list[Record] = []
    i, n = len(FILE_MAGIC), len(data)
    while i < n:
        if i + HEADER.size > n:
            return out, f"cut off in a record header at byte {i} of {n}"
        magic, rtype, _, length, crc = HEADER.unpack_from(data, i)
        if magic != REC_MAGIC:
            return out, f"bad record magic at byte {i}"
        j = i + HEADER.size
        if j + length > n:
            return out, f"cut off in a record at byte {i} ({n - j} of {length} bytes)"
        payload = data[j : j + length]
        if zlib.crc32(payload) != crc:
            return out, f"bad record checksum at byte {i}"
        out.append(_decode(rtype, payload))
        i = j + length
    return out, None


class Recording:
    """A survey directory opened for reading: ``meta``, ``config``, ``records``."""

    def __init__(self, directory: str | Path, warn: bool = True):
        self.dir = Path(directory)
        if not (self.dir / "stream.rec").exists():
            raise FileNotFoundError(f"{self.dir}: no stream.rec (not a recording directory)")
        self.meta = json.loads((self.dir / "meta.json").read_text())
        self.config = json.loads((self.dir / "config.json").read_text())
        self.records, self.truncated = read_records(self.dir / "stream.rec")
        self.complete = any(r.type == END for r in self.records)
        if warn and self.truncated:
            warnings.warn(
                f"{self.dir}: {self.truncated}; replaying up to the last whole record",
                RecordingWarning,
                stacklevel=2,
            )
        elif warn and not self.complete:
            warnings.warn(
                f"{self.dir}: no end record (the daemon did not close it); "
                "replaying every whole record",
                RecordingWarning,
                stacklevel=2,
            )

    def frames(self) -> Iterator[FrameBlock]:
        for r in self.records:
            if r.type == FRAMES:
                yield r.frames

    @property
    def n_frames(self) -> int:
        return sum(len(r.frames) for r in self.records if r.type == FRAMES)
